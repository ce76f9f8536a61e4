"""A pygame window that shows RGB frames (``render_mode="human"``).

pygame is imported when a :class:`Viewer` is made, never on import of the
package. Under ``SDL_VIDEODRIVER=dummy`` it runs without a display (tests, CI).
"""

from __future__ import annotations

import numpy as np


class Viewer:
    """A window showing ``(H, W, 3) uint8`` frames at up to ``fps`` frames per second.

    Args:
        title: Window caption.
        fps: Frame rate cap (the environments pass their ``metadata["render_fps"]``).
    """

    def __init__(self, title: str = "warehouse_marl", fps: float = 10.0):
        try:
            import pygame
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise ImportError('render_mode="human" needs pygame: pip install "warehouse-marl[render]"') from exc
        self._pygame = pygame
        pygame.display.init()
        pygame.display.set_caption(title)
        self.fps = fps
        self._clock = pygame.time.Clock()
        self._screen = None
        self.closed = False

    def show(self, frame: np.ndarray) -> None:
        """Draw a frame and wait so the window runs at ``fps``; a closed window stays closed."""
        if self.closed:
            return
        pygame = self._pygame
        height, width = frame.shape[:2]
        if self._screen is None or self._screen.get_size() != (width, height):
            self._screen = pygame.display.set_mode((width, height))
        for event in pygame.event.get():
            if event.type == pygame.QUIT:
                self.close()
                return
        surface = pygame.surfarray.make_surface(np.ascontiguousarray(frame.transpose(1, 0, 2)))
        self._screen.blit(surface, (0, 0))
        pygame.display.flip()
        self._clock.tick(self.fps)

    def close(self) -> None:
        """Close the window."""
        if not self.closed:
            self._pygame.display.quit()
            self.closed = True
