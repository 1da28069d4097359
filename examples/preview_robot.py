"""Preview robots the toolkit did not build: example-robot-data's UR5 (DAE meshes) and its human
(STL meshes), each drawn from its own visual geometry placed by Pinocchio forward kinematics
through a joint sweep, as one offline HTML file; then the clearance of a prosthetic elbow on that
human, and optionally the same sweep in the live viewer (127.0.0.1 only).

    .venv/bin/python examples/preview_robot.py [OUT_DIR] [--live SECONDS]

The same from the command line: ``synergy preview --urdf PATH [--package-dir DIR] [--up y] -o
OUT.html`` and ``synergy view --urdf PATH --loop``.
"""

import sys
from pathlib import Path

from toolkit.arm.human_description import HUMAN_URDF, human_description_arm
from toolkit.arm.loading import example_robot_data_dir, load_urdf_geometry
from toolkit.viz import scene, skeleton

args = [a for a in sys.argv[1:] if not a.startswith("--")]
out = Path(args[0]) if args else Path("out")
live = float(sys.argv[sys.argv.index("--live") + 1]) if "--live" in sys.argv else None
ur5_urdf = example_robot_data_dir() / "example-robot-data/robots/ur_description/urdf/ur5_robot.urdf"

for name, urdf, up in (("ur5", ur5_urdf, "z"), ("human", HUMAN_URDF, "y")):
    model, visual = load_urdf_geometry(urdf)  # meshes resolved through example-robot-data's package dir
    meshes = sorted({Path(o.meshPath).suffix for o in visual.geometryObjects})
    sk = skeleton.urdf_skeleton(model, visual, up=up, duration=4.0)
    path = scene.export_skeleton(sk, out / f"preview_{name}.html", force=True)
    print(f"{name}: {model.nq} joints, {visual.ngeoms} visual objects ({', '.join(meshes)}) -> {path} "
          f"({path.stat().st_size / 1e6:.1f} MB)")

# The human as an arm with a prosthetic left elbow: how close does the forearm come to the body?
arm = human_description_arm()
c = arm.clearance(arm.neutral())
print(f"human_description, arms hanging: prosthesis {c.distance * 1e3:.1f} mm from the body "
      f"({c.prosthetic} / {c.body})")

if live is not None:
    from toolkit.viz.live import LiveViewer

    model, visual = load_urdf_geometry(ur5_urdf)
    with LiveViewer() as viewer:
        print(f"live viewer: open {viewer.url} (plays for {live:g} s)")
        viewer.play(skeleton.urdf_skeleton(model, visual, up="z"), loop=True, duration=live)
    print("live viewer stopped")
