"""README.md's Python example runs as written (its first part: one volume to a posture)."""

from __future__ import annotations

import re
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_the_readme_s_one_frame_example_runs():
    text = README.read_text()
    block = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    # the part before the synthetic sequences (those synthesize and pose whole clips: minutes)
    head = block.split("# a synthetic body with exact ground truth")[0]
    assert "posture" in head and "nssjax.run(" in head, "the README's first example changed: update this test"
    scope: dict = {}
    exec(compile(head, str(README), "exec"), scope)  # noqa: S102 (the README's own code)
    body, result = scope["body"], scope["result"]
    assert result.n_limbs == 5
    assert body.local_rotations.shape == (10, 3, 3)
    assert body.joints["arm1_bend"].shape == (3,)
    # the posture from the curve equals the one the run made
    assert abs(result.posture.pelvis - body.pelvis).max() < 1e-9
