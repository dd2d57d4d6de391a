"""Writing a RAPID module to a file (`spraytaichi.io.rapid`); the text itself is tested in
test_robot_kinematics.py."""

import numpy as np
import pytest

from spraytaichi.errors import OutputError
from spraytaichi.io.rapid import write_rapid_module
from spraytaichi.robot.rapid import rapid_module_text


def test_write_rapid_module_writes_the_text_as_it_is(tmp_path):
    rng = np.random.default_rng(5)
    q = rng.uniform(-1.0, 1.0, (7, 6))
    times = np.cumsum(rng.uniform(0.01, 0.2, 7))
    text = rapid_module_text(q, times, module_name="HoodPath", zone="z5")
    path = write_rapid_module(tmp_path / "hood.mod", text)
    assert path == tmp_path / "hood.mod"
    assert path.read_text() == text


def test_write_rapid_module_needs_an_existing_folder():
    text = rapid_module_text(np.zeros((2, 6)), [0.0, 1.0])
    with pytest.raises(OutputError, match="folder"):
        write_rapid_module("/nonexistent_folder_xyz/a.mod", text)
