"""Draw each task's cell numbers onto a rendered view: docs/cells_<task>.png (used by the README)."""
import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from scenes.layout import get_layout                        # noqa: E402
from scenes.observe import Renderer, look_at, sample_factors  # noqa: E402
from scenes.rules import TASKS                              # noqa: E402

SIZE = 384
VIEW = {"box_manipulation": "top", "box_stacking": "front", "shelf_arrangement": "front"}
STATE = {"box_manipulation": "110100100", "box_stacking": "111100000", "shelf_arrangement": "10100110"}


def project(point, X_WC, fov_y_deg, size):
    p_C = X_WC.inverse().multiply(np.asarray(point, float))
    f = size / 2 / np.tan(np.deg2rad(fov_y_deg) / 2)
    return int(size / 2 + f * p_C[0] / p_C[2]), int(size / 2 + f * p_C[1] / p_C[2])


def main(out_dir="docs"):
    for task in TASKS:
        layout, view = get_layout(task), VIEW[task]
        factors = sample_factors(task, STATE[task], view, np.random.default_rng(0))
        factors.eye_offset = factors.target_offset = [0.0, 0.0, 0.0]
        factors.blur_sigma, factors.exposure, factors.white_balance = 0.0, 1.0, [1.0, 1.0, 1.0]
        rgb = Renderer(task).render(STATE[task], factors, SIZE).copy()
        cam = layout.cameras[view]
        X_WC = look_at(cam.eye, cam.target)
        for k, cell in enumerate(layout.cells):
            lift = 0.03 if task != "box_stacking" else 0.028
            u, v = project(cell + np.array([0, 0, lift]), X_WC, cam.fov_y_deg, SIZE)
            cv2.putText(rgb, str(k), (u - 6, v + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 0), 4, cv2.LINE_AA)
            cv2.putText(rgb, str(k), (u - 6, v + 6), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
        cv2.putText(rgb, f"{task}  state {STATE[task]}", (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1,
                    cv2.LINE_AA)
        path = Path(out_dir) / f"cells_{task}.png"
        cv2.imwrite(str(path), cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
        print(path)


if __name__ == "__main__":
    main(*sys.argv[1:])
