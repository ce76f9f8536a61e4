# Developer shortcuts. Each target makes .venv on first use.
PY := .venv/bin/python
# The lifelong track's ranked scenarios (warehouse_marl.evaluation.leaderboard.TRACK_SCENARIOS["lifelong"]).
LIFELONG_BOARD := S1A3-P85-v0,S2A4-P70-v0,S2A4-P85-v0,S2A4-P95-v0,S2A8-P85B-v0,S2A8-K12-v0

.PHONY: install test evaluate bench calibrate maps leaderboard bounds best-known headroom results marl site clean

.venv:
	python3 -m venv .venv

install: .venv  ## editable install with the test tools (torch first: the CPU build)
	.venv/bin/pip install torch==2.13.0
	.venv/bin/pip install -e ".[test]"

test: install  ## the test suite (what CI runs)
	$(PY) -m pytest -q

evaluate: install  ## STD and random on the paper's three scenarios, official seeds
	.venv/bin/warehouse-marl evaluate --scenario all --policy std,random --replications 100

bench: install  ## speed benchmarks
	$(PY) benchmarks/sim_speed.py
	$(PY) benchmarks/lookahead_speed.py

calibrate: install  ## STD vs the paper's Tables 2-5 on dev seeds, with rule variants
	$(PY) benchmarks/calibrate.py --variants

leaderboard: install  ## score both tracks' baseline entries again (after any change to the simulator's numbers or the schema)
	rm -f leaderboard/entries/*.json leaderboard/lifelong/entries/*.json  # an entry of an older schema blocks submit; the old ones stay in git
	.venv/bin/warehouse-marl submit leaderboard/baselines/std.py --name std --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/random.py --name random --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/planner_traffic.py --name planner-traffic --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/paper_dqn.py --name paper-dqn --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/paper_dqn_shield.py --name paper-dqn-shield --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/rollout.py --name rollout --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/rollout_flow.py --name rollout-flow --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/search.py --name search --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/plan.py --name plan --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/distilled.py --name distilled --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/ippo.py --name ippo --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/mappo.py --name mappo --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/std.py --name std --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/fcfs.py --name fcfs --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/std_age.py --name std-age --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/rollout.py --name rollout --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/distilled.py --name distilled --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/ippo.py --name ippo --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	.venv/bin/warehouse-marl submit leaderboard/baselines/mappo.py --name mappo --scenario $(LIFELONG_BOARD) --overwrite --workers 2
	$(PY) tools/results_doc.py

bounds: install  ## recompute the shipped per-seed lower bounds (maps/bounds.json) on the official seeds
	.venv/bin/warehouse-marl bounds --scenario all --seed-set official --write --workers 2
	$(PY) tools/results_doc.py

best-known: install  ## search the official seeds' best-known solutions with traffic again, keeping the better per seed (maps/best_known.json; about 40 min on 2 cores)
	.venv/bin/warehouse-marl best-known --scenario all --seed-set official --budget-s 20 --workers 2 --write
	$(PY) tools/results_doc.py

headroom: install  ## the look-ahead baselines against STD on the official seeds (docs/headroom.md)
	.venv/bin/warehouse-marl evaluate --scenario all --policy std,rollout,rollout-flow,plan --replications 100 --workers 2

results: install  ## docs/results.md and the README's results table, from leaderboard/entries and maps/bounds.json (seconds)
	$(PY) tools/results_doc.py

marl: install  ## train IPPO and MAPPO, 3 seeds on both tracks (runs/marl/; about 15 min a run on one core, two at a time), then ship them and write their model cards
	for t in paper lifelong; do for s in 0 1 2; do for a in ippo mappo; do echo "$$a $$t $$s"; done; done; done | \
	  xargs -P 2 -L 1 sh -c '.venv/bin/warehouse-marl train-marl --algo $$0 --track $$1 --seed $$2 --out runs/marl/$$0-$$1-s$$2 --no-progress'
	$(PY) tools/marl_card.py --ship runs/marl

site: install  ## the leaderboard as a static web site in site/ (docs/site.md) and its screenshots docs/site_index.png, docs/site_rollout.png (needs Chromium: tools/install_browser.sh)
	.venv/bin/warehouse-marl leaderboard --html site
	$(PY) tools/site_screenshot.py --site site --out docs

maps: install  ## regenerate maps/S1.txt and maps/S2.txt (then scenario versions need a bump)
	$(PY) tools/make_maps.py

clean:
	rm -rf .venv build dist *.egg-info .pytest_cache .hypothesis
