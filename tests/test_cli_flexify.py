"""fjr flexify: writes a model that loads under the convention; bad input exits 2 with one line."""

from __future__ import annotations

import numpy as np

from fjr_mujoco.cli import main
from fjr_mujoco.robot import load_robot

RIGID = """<mujoco model="rigid2"><compiler angle="radian"/><worldbody>
<body name="a" pos="0 0 1"><joint name="shoulder" type="hinge" axis="0 1 0"/>
<geom type="capsule" fromto="0 0 0 0.5 0 0" size="0.03" mass="2"/>
<body name="b" pos="0.5 0 0"><joint name="elbow" type="hinge" axis="0 1 0"/>
<geom type="capsule" fromto="0 0 0 0.4 0 0" size="0.025" mass="1"/></body></body></worldbody></mujoco>"""


def test_flexify_writes_per_joint_values(tmp_path, capsys):
    src = tmp_path / "rigid.xml"
    src.write_text(RIGID)
    out = tmp_path / "flex.xml"
    assert main(["flexify", str(src), str(out), "--stiffness", "200,150", "--rotor-inertia", "0.2",
                 "--motor-damping", "0.5"]) == 0
    r = load_robot(out)
    assert r.joint_names == ("shoulder", "elbow")
    assert list(r.stiffness) == [200.0, 150.0]  # exact: values copied into the MJCF
    # the rotor body flexify adds carries its own ~1e-9 kg m^2 besides the armature: rtol 1e-6
    np.testing.assert_allclose(r.rotor_inertia, [0.2, 0.2], rtol=1e-6)


def test_flexify_bad_input_exits_2_one_line(tmp_path, capsys):
    src = tmp_path / "rigid.xml"
    src.write_text(RIGID)
    for argv in (["flexify", str(tmp_path / "missing.xml"), str(tmp_path / "o.xml")],
                 ["flexify", str(src), str(tmp_path / "o.xml"), "--stiffness", "-1"],
                 ["flexify", str(src), str(tmp_path / "o.xml"), "--stiffness", "1,2,3"]):
        assert main(argv) == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1 and err.startswith("fjr: error:")
