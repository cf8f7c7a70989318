"""Names and paths shared across mjnav: one place, so the model file and the code agree."""

from mjnav import resources

# Data paths, right for a checkout, an editable install and a wheel (see mjnav/resources.py).
PACKAGE_DIR = resources.PACKAGE_DIR
DATA_DIR = resources.data_dir()  # holds models/ and scenes/: the repository root in a checkout
REPO_DIR = DATA_DIR  # old name; in a wheel there is no repository, only the package data
MODELS_DIR = resources.models_dir()
SCENES_DIR = resources.scenes_dir()
DEFAULT_ROBOT_MODEL = resources.default_robot_model()

# Element names inside models/diffdrive/diffdrive.xml (before the per-robot prefix).
BASE_BODY = "base"
ROOT_JOINT = "root"
CHASSIS_GEOM = "chassis"
CASTER_GEOM = "caster"
HEADING_GEOM = "heading"
LOOKAHEAD_SITE = "lookahead"
SENSOR_SITE = "sensor"
WHEEL_BODIES = ("wheel_left", "wheel_right")
WHEEL_JOINTS = ("wheel_left", "wheel_right")
WHEEL_GEOMS = ("wheel_left", "wheel_right")
WHEEL_ACTUATORS = ("wheel_left", "wheel_right")

# Fixed proportions of the robot model (fractions of the parametrised sizes).
WHEEL_HALF_WIDTH = 0.01  # m
CHASSIS_HALF_HEIGHT = 0.02  # m
CHASSIS_CLEARANCE = 0.5  # chassis bottom above the floor, in wheel radii
CASTER_RADIUS = 0.5  # in wheel radii
CASTER_X = 0.7  # caster behind the axle, in body radii
COM_X = 0.3  # centre of mass behind the axle, in body radii
WHEEL_MASS_FRACTION = 0.05  # of the robot's total mass, per wheel
WHEEL_TIME_CONSTANT = 0.01  # s, sets the velocity actuator gain kv = m R^2 / (2 T)

# Geom group of everything mjnav adds for looks only (markers, headings): never collides.
VISUAL_GROUP = 2

# Limits on what a scenario may ask for, each with the reason it needs one.
MAX_ROBOTS = 10_000  # robots in a scenario: the largest the scaling benchmark runs (both worlds)
MAX_MOVERS = 1_000  # movers in a scenario: each is a MuJoCo body and a sensed agent
MAX_PILLARS = 10_000  # pillars of one <pillars> field: each is a static geom the routes plan around
MAX_WORLD_COPIES = 10_000  # copies nested <replicate> elements in <world> make of one element
MAX_MOVER_RADIUS = 2.0  # m: a mover is an agent the robots sense and pass (a person, a cart, a robot)
VALIDATE_BUILDS_UP_TO = 500  # robots `mjnav validate` builds whole; a larger fleet is checked one robot of each kind
# building a scene's model (`compose.build_seconds`): composing and parsing it is linear (`mjnav.fleet`), MuJoCo's
# compiler quadratic (mj_setConst; `benchmarks/mujoco_upstream.py`); measured by `benchmarks/scaling.py`
BUILD_S_PER_ROBOT = 0.25e-3  # composing and parsing: 0.32 s for 1000 robots, 2.5 s for 10,000
BUILD_S_PER_ROBOT_SQUARED = 1.3e-6  # MuJoCo compile(): 1.3 s for 1000 robots, 132 s for 10,000
# The longest physics step a scenario gets by default (config.default_timestep): any control rate gets whole steps.
# 4 ms would halve the physics and keeps the open-loop fidelity figures, but doubles the wheel servo's tracking error
# at the end of a period (7.2 -> 12.5 mm/s), which is outside the filter's margin, and the stress suite then finds
# contacts at 10 Hz with sensor noise (`benchmarks/physics_cost.py`; docs/performance.md "Physics")
MAX_DEFAULT_TIMESTEP = 0.002
# MuJoCo's arena (contacts, constraint rows, scratch) for a scene: ARENA_BASE_BYTES + ARENA_BYTES_PER_ROBOT each
# + the scratch its collision broad phase takes, 4 bytes x nbody^2 (two int buffers sized for every pair of bodies,
# mj_collision and its sweep-and-prune); MuJoCo's own default, 40 bytes x (nv + 500)^2, is 70x what 1000 robots use
# and cannot be allocated for 4000 (`benchmarks/scaling.py` prints the use)
ARENA_BASE_BYTES = 32 << 20
ARENA_BYTES_PER_ROBOT = 64 << 10  # 20x what a robot's three floor contacts and their rows take
MAX_RECORDING_BYTES = 4 << 30  # an in-memory recording is preallocated for the whole run before it starts
RECORDING_FLUSH_S = 5.0  # s simulated between flushes of a recording streamed to a file (`record_to`, run --out)
RECORDING_FLUSH_BYTES = 32 << 20  # sooner for a large fleet: at most this much of per-step rows held between flushes

# What lxml may do with a scenario, a world include or <world>'s MJCF: no entities, no DTD, no network, no huge trees
# (lxml's defaults already refuse external entities, entity bombs and XInclude, which is never processed).
SAFE_XML = {"resolve_entities": False, "no_network": True, "huge_tree": False, "load_dtd": False}
