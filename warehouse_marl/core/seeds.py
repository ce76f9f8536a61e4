"""Replication seeds: the published evaluation sets and the training range.

Every reported number is a mean over replications, and a replication is a pure
function of (scenario, policy, seed). Publishing the seeds makes every table
reproducible and lets two dispatchers be compared *paired*: replication ``i``
of each policy sees the same tasks and start cells.

Three kinds of seed, provably disjoint:

* ``official``: 100 seeds per paper scenario, the ones results are reported
  on. **Never use them for training, tuning, model selection or early
  stopping**; a number measured on seeds a model was fitted to is not a
  benchmark result.
* ``dev``: 100 further seeds per scenario for development: tuning
  hyper-parameters, choosing checkpoints, debugging. Disjoint from every
  official seed.
* training: :func:`training_seeds`, integers ``>= 2**31``. All official and
  dev seeds are in ``[1, 2**31)``, so no training seed can be one of them.

The official and dev seeds were drawn once and are pasted below as literals:
they are data, and must never change. (Provenance: 600 distinct draws of
``default_rng(SeedSequence(218654606723050218132195816939360678537)).integers(1, 2**31)``,
repeats rejected, in the order official S1A2, S2A3, S2A4, then dev S1A2, S2A3,
S2A4.) A seed set is keyed by the scenario's *name*, the id without its
version (``"S2A4"`` for ``"S2A4-v0"``), so a new version of a scenario is
evaluated on the same seeds. A name without a published set (a custom map)
gets seeds derived deterministically from the name (see :func:`all_seeds`),
still in ``[1, 2**31)`` and disjoint from the published seeds.
"""

from __future__ import annotations

import functools
import hashlib
from collections.abc import Mapping
from types import MappingProxyType

SEED_SETS = ("official", "dev")
"""The names of the evaluation seed sets."""

SEEDS_PER_SET = 100
"""Seeds in each (scenario, seed set)."""

TRAINING_SEED_BASE = 2**31
"""The smallest training seed; every evaluation seed is below it."""

# fmt: off
_OFFICIAL_S1A2 = (
    1205762772, 1146966802, 59562919, 1541209246, 1803823534, 517636606, 108763636,
    1651859587, 490846266, 1728438741, 606579866, 587276982, 2005351870, 187139566,
    774743641, 1360030105, 1499441596, 1923315932, 1922860899, 336769265, 1942254436,
    1552579838, 260302872, 256584306, 1468293396, 83154393, 1270641522, 49646096,
    1381821236, 2038429122, 702257768, 1074925164, 536083308, 1211022166, 564268690,
    1249159474, 1819107880, 237873535, 1426756647, 1336806812, 1644185853, 1166589167,
    2087728274, 39346206, 613961603, 1625340541, 1222696366, 1976238017, 1101005534,
    1841486572, 184919946, 29322949, 1902806377, 449148552, 317140262, 1462133809,
    1754581792, 1223055022, 706643562, 1639331434, 1090990988, 561796943, 1084280405,
    173033663, 565126527, 362343651, 111087886, 1930316730, 740239283, 1305716451,
    1419616349, 1383610727, 1823840256, 1434000249, 2049483023, 1378985972, 915647257,
    2011696324, 715224091, 610212264, 851319903, 1361669064, 1793773224, 932688427,
    830367816, 1883551721, 1304919683, 1743070251, 303441211, 1560403795, 1108486152,
    1132862128, 1815795927, 681467553, 1409901529, 1284117412, 1516409369, 1221154825,
    486186701, 1835490707,
)

_OFFICIAL_S2A3 = (
    47041510, 1723555123, 1367744687, 635946390, 886719963, 285814783, 66020645,
    67110034, 2049251339, 1422926876, 955238552, 1267443359, 448733669, 1988857830,
    1684145782, 1205035474, 541463504, 405379120, 1123834813, 630221237, 1337843120,
    1422722220, 2068892000, 1881971478, 1442030549, 1331576290, 868866865, 1918655177,
    1106409583, 705735903, 2093233016, 301294654, 1332316194, 741684677, 1012811126,
    1906483665, 71865603, 418562177, 1757110615, 1405888100, 1644492283, 1699135565,
    1520886159, 145335328, 1965258641, 2132850307, 894260319, 1097207875, 2120098786,
    1298379333, 1061558807, 699836603, 1189103659, 853378503, 1145724383, 607013457,
    925633685, 219103810, 1987430846, 1568322235, 496813422, 1920120213, 1130754808,
    61646809, 637811211, 1132014581, 2054332608, 666643484, 591226993, 1501596528,
    1686089757, 1818052604, 1500025814, 1347720882, 102302655, 63760138, 1052864980,
    362196280, 509972244, 124608870, 1077867221, 1193672665, 822569552, 2093483826,
    648571809, 2139341235, 1134612681, 1320126132, 1431138099, 1972125388, 2144458860,
    1929365641, 1315144594, 1468494677, 260187769, 1459659903, 255414696, 1540747688,
    562132713, 1349842435,
)

_OFFICIAL_S2A4 = (
    1995114422, 497331500, 1575621951, 735298263, 2054726337, 1409677426, 337879917,
    623730093, 412429755, 1934118344, 402288867, 2038636360, 139102312, 2007221929,
    1171307006, 1597512443, 581031093, 1936535266, 38177589, 1536400380, 1967603420,
    67409072, 105251739, 904849260, 697218237, 1130482614, 759881541, 1765820594,
    434570371, 701963095, 1971882834, 1858070678, 100996514, 840009801, 1391693969,
    393047504, 958970364, 1246149526, 374430307, 216713010, 131435891, 767233590,
    1731342883, 279426017, 1345507402, 617138879, 1197844755, 1110898016, 592047209,
    1195648374, 1655300932, 609438507, 1246822032, 1686332334, 7128075, 1913867732,
    1207501878, 1148787528, 126920390, 69007591, 1157727007, 928276180, 922698859,
    77362338, 1156110252, 850500173, 102355359, 918483126, 710203030, 673264077,
    222705764, 1075065995, 1821921904, 433939497, 1569644105, 2043201713, 429465748,
    766937062, 152380246, 1398129150, 500685544, 568566406, 1533675873, 1612045662,
    896087319, 782884334, 1515368125, 2118201353, 1148034755, 414143198, 1802478735,
    1116092545, 1547425386, 171725808, 1726540060, 1317623579, 1546987738, 1628441634,
    1021032505, 1774956641,
)

_DEV_S1A2 = (
    1802196980, 1514236553, 1138984829, 440112794, 737028713, 1590370259, 1700753604,
    1284921673, 1916301510, 1438059288, 1425231296, 1114698821, 1468917556, 1411129332,
    251416669, 1987347194, 1256267668, 121917953, 1981091957, 1343802484, 1404910330,
    1774728752, 1223641996, 1308029135, 1592133774, 1026513743, 709331588, 891787569,
    240074218, 66065113, 822261743, 1703960764, 876035207, 796381265, 457447272,
    447002839, 1132844998, 1652351412, 1038776845, 1207267990, 1716819606, 1743641998,
    1085034868, 1570931158, 1256252024, 292692865, 100503847, 1160075702, 153361006,
    290414958, 886543080, 940078127, 791723443, 1034567915, 1826210053, 632153332,
    548930769, 1290997291, 1685383978, 435319880, 646882060, 839698757, 2058267544,
    75588045, 967728379, 1568778061, 1448691676, 1950577151, 1753183900, 2070494237,
    1057421023, 1501164751, 543908033, 2134846543, 1947257288, 1838068439, 704101937,
    24391790, 1200562242, 1058979052, 998673999, 1352253209, 13598347, 1096917979,
    552031925, 930469996, 1846458075, 267393546, 1314247444, 598917872, 1541974067,
    616785076, 1457869239, 761685598, 1396161062, 324308936, 607481950, 1276507441,
    2097277831, 2084194677,
)

_DEV_S2A3 = (
    1860647532, 1627701605, 1919799564, 791871848, 1414330296, 1710367905, 294445470,
    1096120737, 1324939, 947225717, 1289469385, 1755828701, 437653351, 1300567308,
    308997320, 241448414, 84332609, 969319349, 1402002854, 1769067493, 1805900315,
    449607327, 248214893, 1297833810, 24089720, 1627888326, 773609401, 1735301072,
    857746409, 1925471763, 1420236346, 1802064450, 972600619, 680078371, 1248471913,
    1952808671, 880579162, 1927306912, 1741020673, 1592465522, 1338070315, 2083866875,
    1564979225, 245444418, 24543265, 664491523, 1399270483, 1943893514, 730117903,
    1824202722, 556648604, 343402335, 2035615407, 729313027, 982659703, 1918422691,
    403545932, 1472422508, 1911165367, 1818823705, 338768209, 146716141, 227421639,
    638005458, 1470342988, 219239307, 609158343, 2132562857, 1596564254, 463198703,
    646027110, 847074090, 661954700, 681838053, 1480478655, 1213521807, 776563968,
    1595564500, 1766378934, 538735846, 1648926945, 2126177198, 778962326, 1090261165,
    119589741, 694209095, 940980426, 1775464382, 2039156173, 1416182030, 916615438,
    345338615, 1940791602, 1112304787, 1614995770, 316381492, 1833116669, 601278955,
    357828203, 332710675,
)

_DEV_S2A4 = (
    683004791, 406689945, 2081495524, 845963446, 795934063, 1158974177, 1191685766,
    747441557, 1130937367, 1626084765, 582264387, 271267101, 1553785654, 597708000,
    2057143992, 1134991611, 1597673541, 1634467433, 1645665630, 1405718301, 1778329407,
    1159170970, 813104081, 92599891, 1087645220, 1796068730, 1743298301, 1672382904,
    1224869953, 2125810392, 1324202897, 1207394505, 375045531, 1088727333, 947510874,
    2131223578, 1314548821, 294293187, 1010727330, 1572048026, 265319252, 52662291,
    555920551, 1768059852, 1198650288, 1965438764, 981290066, 299517036, 1399553542,
    1290108590, 140436343, 1141170090, 229702996, 98257749, 530698405, 1164705776,
    1388262947, 1272287805, 445463760, 1819532261, 953420580, 352386812, 1524655822,
    607439217, 2083045287, 995075657, 678783885, 399360603, 1576480193, 1334900576,
    2031720701, 560504052, 829789006, 2036114124, 223327562, 288076434, 410317880,
    1027545729, 1479572801, 1495014819, 725003548, 1756064157, 1018397221, 1394808687,
    759950858, 21382484, 1282934880, 339608036, 1038115609, 525051011, 1423440643,
    1373651406, 1168174720, 1176073142, 2128825216, 1321811962, 328621078, 1352357683,
    1008855587, 1102836016,
)
# fmt: on

OFFICIAL_SEEDS: Mapping[str, tuple[int, ...]] = MappingProxyType(
    {"S1A2": _OFFICIAL_S1A2, "S2A3": _OFFICIAL_S2A3, "S2A4": _OFFICIAL_S2A4}
)
"""Official evaluation seeds per scenario name. Report results on these; never train or tune on them."""

DEV_SEEDS: Mapping[str, tuple[int, ...]] = MappingProxyType(
    {"S1A2": _DEV_S1A2, "S2A3": _DEV_S2A3, "S2A4": _DEV_S2A4}
)
"""Development seeds per scenario name, for tuning and model selection."""

_PUBLISHED = {"official": OFFICIAL_SEEDS, "dev": DEV_SEEDS}


def scenario_name(scenario_id: str) -> str:
    """The key of a scenario's seed sets: its id without the version, upper-cased.

    Args:
        scenario_id: A scenario id (``"S2A4-v0"``) or bare name (``"s2a4"``).

    Returns:
        The name, e.g. ``"S2A4"``.
    """
    name, sep, version = scenario_id.rpartition("-v")
    if sep and name and version.isdigit():
        scenario_id = name
    return scenario_id.upper()


def training_seeds(n: int, start: int = 0) -> range:
    """Seeds for training: ``n`` consecutive integers from ``2**31 + start``.

    They are disjoint from every official and dev seed (all below ``2**31``),
    whatever ``n`` and ``start``.

    Args:
        n: How many seeds.
        start: Offset of the first seed from ``2**31`` (e.g. a worker's share).

    Returns:
        ``range(2**31 + start, 2**31 + start + n)``.

    Raises:
        ValueError: ``n`` or ``start`` is negative.
    """
    if n < 0 or start < 0:
        raise ValueError(f"training_seeds needs n >= 0 and start >= 0, got n={n}, start={start}")
    return range(TRAINING_SEED_BASE + start, TRAINING_SEED_BASE + start + n)


def is_training_seed(seed: int) -> bool:
    """Whether ``seed`` is in the training range (``>= 2**31``)."""
    return seed >= TRAINING_SEED_BASE


@functools.lru_cache(maxsize=64)
def _derived(name: str) -> tuple[tuple[int, ...], tuple[int, ...]]:
    """``(official, dev)`` seeds of a name without a published set.

    The sha256 of the name seeds a ``numpy.random.SeedSequence``, whose 32-bit
    state words, masked to 31 bits, are taken in order, skipping zero, repeats
    and published seeds: the first ``SEEDS_PER_SET`` are official, the next
    ``SEEDS_PER_SET`` dev.
    """
    import numpy as np

    published = {s for table in _PUBLISHED.values() for seeds in table.values() for s in seeds}
    entropy = int.from_bytes(hashlib.sha256(f"warehouse_marl seeds v1: {name}".encode()).digest(), "big")
    size = 4 * SEEDS_PER_SET
    while True:
        words = np.random.SeedSequence(entropy).generate_state(size, dtype=np.uint32) & 0x7FFFFFFF
        picked: list[int] = []
        for word in words.tolist():
            if word and word not in published and word not in picked:
                picked.append(word)
                if len(picked) == 2 * SEEDS_PER_SET:
                    return tuple(picked[:SEEDS_PER_SET]), tuple(picked[SEEDS_PER_SET:])
        size *= 2


def all_seeds(scenario_id: str, seed_set: str = "official") -> tuple[int, ...]:
    """Every seed of a scenario's seed set, in order.

    Args:
        scenario_id: Scenario id or name; case and version are ignored.
        seed_set: ``"official"`` or ``"dev"``.

    Returns:
        The published seeds for S1A2, S2A3 and S2A4. For any other name, seeds
        derived deterministically from the name (stable across runs and
        machines, in ``[1, 2**31)``, disjoint from the published seeds and
        from the training range, official disjoint from dev).

    Raises:
        ValueError: Unknown ``seed_set``.
    """
    if seed_set not in SEED_SETS:
        raise ValueError(f"unknown seed set {seed_set!r}; valid: {', '.join(SEED_SETS)}")
    name = scenario_name(scenario_id)
    table = _PUBLISHED[seed_set]
    if name in table:
        return table[name]
    official, dev = _derived(name)
    return official if seed_set == "official" else dev


def seeds_for(scenario_id: str, seed_set: str = "official", n: int | None = None) -> tuple[int, ...]:
    """The first ``n`` seeds of a scenario's seed set.

    Args:
        scenario_id: Scenario id or name, e.g. ``"S2A4-v0"``.
        seed_set: ``"official"`` or ``"dev"``.
        n: How many (``None``: all of them).

    Returns:
        The seeds, in the set's order (so the first ``n`` are a prefix of the
        first ``n + 1``).

    Raises:
        ValueError: Unknown seed set, ``n < 1``, or ``n`` more than the set
            holds (the message says how many it holds).
    """
    seeds = all_seeds(scenario_id, seed_set)
    if n is None:
        return seeds
    if n < 1:
        raise ValueError(f"need at least 1 seed, got n={n}")
    if n > len(seeds):
        raise ValueError(
            f"the {seed_set!r} seed set of {scenario_id} has {len(seeds)} seeds; {n} were asked for"
        )
    return seeds[:n]


__all__ = [
    "DEV_SEEDS",
    "OFFICIAL_SEEDS",
    "SEEDS_PER_SET",
    "SEED_SETS",
    "TRAINING_SEED_BASE",
    "all_seeds",
    "is_training_seed",
    "scenario_name",
    "seeds_for",
    "training_seeds",
]
