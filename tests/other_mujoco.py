"""Load famjoco's rewritten MJCF with a different MuJoCo (the PyPI build) and print
the fields a context sets, as JSON, so the Rust test can compare them."""
import json
import sys

import mujoco

m = mujoco.MjModel.from_xml_string(sys.stdin.read())
print(json.dumps({
    "version": mujoco.__version__,
    "gravity": list(m.opt.gravity),
    "body_mass": list(m.body_mass),
    "geom_friction": [list(r) for r in m.geom_friction],
    "geom_size": [list(r) for r in m.geom_size],
    "actuator_gear": [float(r[0]) for r in m.actuator_gear],
}))
