"""The WAM + BarrettHand models, checked in a real MultibodyPlant against the published tables.

Every expected number below is typed in from shared/reference/wam-parameters.md (section given per table), not
taken from the SDF files, and the derived quantities (frame moves, reflected inertias, DH chain) are recomputed
here from those tables.
"""

import itertools

import numpy as np
import pytest
from pydrake.geometry import Box, Capsule
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, JointActuatorIndex
from pydrake.systems.framework import DiagramBuilder

from cardswipe_drake.world.robot import (
    CARD_GRIP_FRAME,
    WAM_HOME,
    WAM_JOINT_NAMES,
    add_wam_and_hand,
    models_package_xml,
)

PI = np.pi

# ---- section 2.1: standard DH (a, alpha, d); d7 = 0.06 (manual Table 5 [S2]) because the hand flange is 0.06 m
# from the wrist centre in every simulator model [S3, S4]; libbarrett's 0.0609 would put the flange 0.9 mm further.
DH = [
    (0.0, -PI / 2, 0.0),
    (0.0, PI / 2, 0.0),
    (0.045, -PI / 2, 0.55),
    (-0.045, PI / 2, 0.0),
    (0.0, -PI / 2, 0.3),
    (0.0, PI / 2, 0.0),
    (0.0, 0.0, 0.06),
]
BASE_TO_FRAME0 = 0.346
# The link-5 frame sits at the wrist centre, d5 along its own axis from DH frame 4 (section 2.2).
JOINT_FRAME_SHIFT = [0.0, 0.0, 0.0, 0.0, 0.3, 0.0, 0.0]

# ---- section 3.1: AC-02, DH link frames: mass, COM, (Ixx, Iyy, Izz, Pxy, Pxz, Pyz) at the COM, as published.
AC02 = [
    (10.76768767, (-0.00443422, 0.12189039, -0.00066489),
     (0.13488033, 0.11328369, 0.09046330, -0.00213041, -0.00012485, 0.00068555)),
    (3.87493756, (-0.00236983, 0.03105614, 0.01542114),
     (0.02140958, 0.01377875, 0.01558906, 0.00027172, 0.00002461, -0.00181920)),
    (1.80228141, (-0.03825858, 0.20750770, 0.00003309),
     (0.05911077, 0.00324550, 0.05927043, -0.00249612, 0.00000738, -0.00001767)),
    (2.40016804, (0.00498512, -0.00022942, 0.13271662),
     (0.01491672, 0.01482922, 0.00294463, 0.00001741, -0.00150604, -0.00002109)),
    (0.12376019, (0.00008921, 0.00511217, 0.00435824),
     (0.00005029, 0.00007582, 0.00006270, 0.00000020, -0.00000005, -0.00000359)),
    (0.41797364, (-0.00012262, -0.01703194, 0.02468336),
     (0.00055516, 0.00024367, 0.00045358, 0.00000061, -0.00000074, -0.00004590)),
    (0.06864753, (-0.00007974, 0.00016313, -0.00323552),
     (0.00003773, 0.00003806, 0.00007408, -0.00000019, 0.0, 0.0)),
]
BASE_MASS = 9.97059584
# AC-02 base frame (origin at frame 0, y vertical) as transcribed in S5: COM and (Ixx, Iyy, Izz, Pxy, Pxz, Pyz).
BASE_COM_DOC = (-0.02017671, -0.26604706, -0.14071720)
BASE_INERTIA_DOC = (0.10916849, 0.18294303, 0.11760385, 0.00640270, 0.02557874, 0.00161433)
# S5's product P_xy of link 1 about the DH-frame-1 origin (section 1).
S5_LINK1_PXY_AT_ORIGIN = -0.0079502

# ---- section 3.2: S7's URDF-frame numbers (pos; fullinertia Ixx Iyy Izz Ixy Ixz Iyz), links 1, 2, 4, 5, 6.
S7 = {
    1: ((-0.00443422, -0.00066489, -0.12189039),
        (0.13488033, 0.09046330, 0.11328369, -0.00012485, 0.00213041, -0.00068555)),
    2: ((-0.00236983, -0.01542114, 0.03105614),
        (0.02140958, 0.01558906, 0.01377875, -0.00002461, 0.00027172, 0.00181920)),
    4: ((-0.04001488, -0.1327162, -0.00022942),
        (0.01491672, 0.00294463, 0.01482922, 0.00150604, 0.00001741, 0.00002109)),
    5: ((0.00008921, 0.00435824, -0.00511217),
        (0.00005029, 0.00006270, 0.00007582, -0.00000005, -0.00000020, 0.00000359)),
    6: ((-0.00012262, -0.02468336, -0.01703194),
        (0.00055516, 0.00045358, 0.00024367, 0.00000074, 0.00000061, 0.00004590)),
}

# ---- section 4: limits.  Position: manual Table 6 [S2]; velocity: OpenRAVE maxvel; effort: OpenRAVE maxtorque.
POSITION_LOWER = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0]
POSITION_UPPER = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0]
VELOCITY_LIMIT = [1.5708, 1.0472, 2.0944, 2.0944, 4.1888, 4.1888, 1.0472]
EFFORT_LIMIT = [77.3, 160.6, 95.6, 29.4, 11.6, 11.6, 2.7]
# Motor max continuous torque M1-M7 [S9] and libbarrett's joint-to-motor matrix j2mp [S1].
MOTOR_CONTINUOUS_TORQUE = [1.490, 1.490, 1.490, 1.490, 0.356, 0.356, 0.091]
J2MP = np.array([
    [-42.0, 0, 0, 0, 0, 0, 0],
    [0, 28.25, -16.8155, 0, 0, 0, 0],
    [0, -28.25, -16.8155, 0, 0, 0, 0],
    [0, 0, 0, -18.0, 0, 0, 0],
    [0, 0, 0, 0, 9.7, -9.7, 0],
    [0, 0, 0, 0, 9.7, 9.7, 0],
    [0, 0, 0, 0, 0, 0, -14.93],
])

# ---- section 3.5: AC-02 per motor [S8]: drive inertia at the rotor and reflected at its own drive ratio.
MOTOR_ROTOR_INERTIA = [0.00011631, 0.00011831, 0.00011831, 0.00010686, 0.00001685, 0.00001745, 0.00000142]
MOTOR_REFLECTED = [0.205190, 0.094428, 0.094428, 0.034628, 0.001584, 0.001641, 0.000318]
# The ratio each reflected value was computed with (S8 prints 9.48 for M5/M6, but its values imply j2mp's 9.7).
MOTOR_DRIVE_RATIO = [42.0, 28.25, 28.25, 18.0, 9.7, 9.7, 14.93]
OPENRAVE_ROTOR_INERTIA = [0.201, 0.182, 0.067, 0.034, 0.0033224, 0.0033224, 0.000466939]

HAND_BODIES = ["bhand_palm"] + [f"bhand_finger{k}_{p}" for k in (1, 2, 3) for p in ("proximal", "distal")]
CARD_HALF_THICKNESS = 0.38e-3
PAD_THICKNESS = 1.5e-3  # velcro on each fingertip (barrett_hand.sdf header)


def build(extra_geometry=None):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    parser = Parser(plant)
    parser.SetStrictParsing()
    robot = add_wam_and_hand(plant, parser)
    if extra_geometry is not None:
        extra_geometry(plant)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return plant, robot, diagram, context


@pytest.fixture(scope="module")
def station():
    plant, robot, diagram, root_context = build()
    yield plant, robot, plant.GetMyMutableContextFromRoot(root_context)
    del diagram  # held until the module's tests are done: the contexts point into it


def Rx(angle):
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def homogeneous(R=np.eye(3), p=(0.0, 0.0, 0.0)):
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = p
    return T


def dh_chain(q):
    """[T_base_DH0, T_base_DH1, ..., T_base_DH7] with A_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)."""
    T = homogeneous(p=(0, 0, BASE_TO_FRAME0))
    frames = [T]
    for (a, alpha, d), theta in zip(DH, q):
        ct, st, ca, sa = np.cos(theta), np.sin(theta), np.cos(alpha), np.sin(alpha)
        A = np.array([[ct, -st * ca, st * sa, a * ct], [st, ct * ca, -ct * sa, a * st], [0, sa, ca, d], [0, 0, 0, 1]])
        T = T @ A
        frames.append(T)
    return frames


def expected_link_inertial(i):
    """AC-02 link i moved into its joint-at-proximal frame, products negated into tensor entries (section 1)."""
    (a, alpha, d), shift = DH[i - 1], JOINT_FRAME_SHIFT[i - 1]
    mass, com, (ixx, iyy, izz, pxy, pxz, pyz) = AC02[i - 1]
    R = Rx(alpha)
    I_dh = np.array([[ixx, -pxy, -pxz], [-pxy, iyy, -pyz], [-pxz, -pyz, izz]])
    return mass, R @ np.array(com) + np.array([a, 0.0, d - shift]), R @ I_dh @ R.T


def body_com_and_inertia_at_com(plant, name):
    M_BBo_B = plant.GetBodyByName(name).default_spatial_inertia()
    com = M_BBo_B.get_com()
    return M_BBo_B.get_mass(), com, M_BBo_B.Shift(com).CalcRotationalInertia().CopyToFullMatrix3()


def test_structure(station):
    plant, robot, _ = station
    assert plant.num_positions() == 7 and plant.num_velocities() == 7
    assert plant.num_actuators() == 7
    assert [plant.get_joint_actuator(JointActuatorIndex(i)).joint().name() for i in range(7)] == list(WAM_JOINT_NAMES)
    for name in WAM_JOINT_NAMES:
        joint = plant.GetJointByName(name, robot.wam)
        assert joint.type_name() == "revolute"
        np.testing.assert_array_equal(joint.revolute_axis(), [0, 0, 1])
        assert joint.frame_on_child().body().name() == name.replace("joint", "link")
        assert joint.frame_on_child().GetFixedPoseInBodyFrame().IsExactlyIdentity()
    assert sorted(plant.GetBodyByName(n, robot.hand).name() for n in HAND_BODIES) == sorted(HAND_BODIES)


def test_link_masses(station):
    plant, robot, context = station
    assert plant.GetBodyByName("wam_base").default_mass() == pytest.approx(BASE_MASS, abs=1e-12)
    for i, (mass, _, _) in enumerate(AC02, start=1):
        assert plant.GetBodyByName(f"wam_link{i}").default_mass() == pytest.approx(mass, abs=1e-12)
    # 29.43 kg arm with base (section 3.1): link 1 at 10.77 kg, not the stale 8.39.
    total = plant.CalcTotalMass(context, [robot.wam])
    assert total == pytest.approx(BASE_MASS + sum(mass for mass, _, _ in AC02), abs=1e-12)
    assert total == pytest.approx(29.43, abs=0.005)


@pytest.mark.parametrize("i", range(1, 8))
def test_link_inertials_follow_ac02_and_the_frame_rule(station, i):
    plant, _, _ = station
    mass, com, I = body_com_and_inertia_at_com(plant, f"wam_link{i}")
    expected_mass, expected_com, expected_I = expected_link_inertial(i)
    assert mass == pytest.approx(expected_mass, abs=1e-12)
    np.testing.assert_allclose(com, expected_com, atol=1e-10)
    np.testing.assert_allclose(I, expected_I, atol=1e-10)


@pytest.mark.parametrize("i", sorted(S7))
def test_link_inertials_match_s7_up_to_the_product_sign(station, i):
    """S7 published these frames independently; it kept the document's product signs, so ours are opposite."""
    plant, _, _ = station
    _, com, I = body_com_and_inertia_at_com(plant, f"wam_link{i}")
    s7_com, (ixx, iyy, izz, ixy, ixz, iyz) = S7[i]
    np.testing.assert_allclose(com, s7_com, atol=5e-7)  # S7 rounds a few COMs to 7 digits
    np.testing.assert_allclose([I[0, 0], I[1, 1], I[2, 2]], [ixx, iyy, izz], atol=1e-10)
    np.testing.assert_allclose([I[0, 1], I[0, 2], I[1, 2]], [-ixy, -ixz, -iyz], atol=1e-10)


def test_product_sign_reproduces_s5_inertia_at_the_origin(station):
    """S5's link-1 inertia about the frame origin is what a products-of-inertia document implies (section 1)."""
    plant, _, _ = station
    M_BBo_B = plant.GetBodyByName("wam_link1").default_spatial_inertia()
    I_C = M_BBo_B.CalcRotationalInertia().CopyToFullMatrix3()  # about the link-1 origin = DH frame 1 origin
    R_C_DH1 = Rx(DH[0][1])
    I_DH1 = R_C_DH1.T @ I_C @ R_C_DH1
    assert -I_DH1[0, 1] == pytest.approx(S5_LINK1_PXY_AT_ORIGIN, abs=1e-7)


def test_base_inertial_is_the_ac02_base_turned_z_up(station):
    plant, _, _ = station
    mass, com, I = body_com_and_inertia_at_com(plant, "wam_base")
    # Base frame axes from the document's: x = z_doc, y = x_doc, z = y_doc (y_doc vertical), origin 0.346 lower.
    R_base_doc = np.array([[0, 0, 1], [1, 0, 0], [0, 1, 0]])
    ixx, iyy, izz, pxy, pxz, pyz = BASE_INERTIA_DOC
    I_doc = np.array([[ixx, -pxy, -pxz], [-pxy, iyy, -pyz], [-pxz, -pyz, izz]])
    assert mass == pytest.approx(BASE_MASS, abs=1e-12)
    np.testing.assert_allclose(com, R_base_doc @ BASE_COM_DOC + [0, 0, BASE_TO_FRAME0], atol=1e-10)
    np.testing.assert_allclose(I, R_base_doc @ I_doc @ R_base_doc.T, atol=1e-10)


def test_joint_limits(station):
    plant, robot, _ = station
    joints = [plant.GetJointByName(n, robot.wam) for n in WAM_JOINT_NAMES]
    np.testing.assert_array_equal([j.position_lower_limits()[0] for j in joints], POSITION_LOWER)
    np.testing.assert_array_equal([j.position_upper_limits()[0] for j in joints], POSITION_UPPER)
    np.testing.assert_array_equal([j.velocity_upper_limits()[0] for j in joints], VELOCITY_LIMIT)
    np.testing.assert_array_equal([-j.velocity_lower_limits()[0] for j in joints], VELOCITY_LIMIT)
    efforts = [plant.GetJointActuatorByName(n, robot.wam).effort_limit() for n in WAM_JOINT_NAMES]
    np.testing.assert_array_equal(efforts, EFFORT_LIMIT)


def test_effort_limits_are_a_short_term_peak_of_the_drive_train(station):
    """Between 1x and 2.5x what the motors deliver continuously through the cable drives (any motor mix)."""
    plant, robot, _ = station
    continuous = np.abs(J2MP).T @ MOTOR_CONTINUOUS_TORQUE
    efforts = np.array([plant.GetJointActuatorByName(n, robot.wam).effort_limit() for n in WAM_JOINT_NAMES])
    assert np.all(efforts >= continuous)
    assert np.all(efforts <= 2.5 * continuous)


def test_reflected_rotor_inertia(station):
    plant, robot, _ = station
    actuators = [plant.GetJointActuatorByName(n, robot.wam) for n in WAM_JOINT_NAMES]
    reflected = np.array([a.default_rotor_inertia() * a.default_gear_ratio() ** 2 for a in actuators])
    # Joint-space diagonal of G^T diag(J_m) G, with each J_m read back from S8's reflected value at its own ratio.
    motor_inertia = np.array(MOTOR_REFLECTED) / np.array(MOTOR_DRIVE_RATIO) ** 2
    joint_diagonal = np.diag(J2MP.T @ np.diag(motor_inertia) @ J2MP)
    np.testing.assert_allclose(reflected, joint_diagonal, rtol=1e-9)
    # The same from S8's rotor-inertia column (rounded to 3-5 digits there) and, J1-J6, from OpenRAVE's values.
    from_rotor_column = np.diag(J2MP.T @ np.diag(MOTOR_ROTOR_INERTIA) @ J2MP)
    np.testing.assert_allclose(reflected, from_rotor_column, rtol=0.01)
    np.testing.assert_allclose(reflected[:6], OPENRAVE_ROTOR_INERTIA[:6], rtol=0.05)


def configurations():
    rng = np.random.default_rng(20240607)
    random = [rng.uniform(POSITION_LOWER, POSITION_UPPER) for _ in range(4)]
    return [np.zeros(7), WAM_HOME, *random]


@pytest.mark.parametrize("q", configurations(), ids=["zero", "home", "rand0", "rand1", "rand2", "rand3"])
def test_forward_kinematics_matches_the_dh_chain(station, q):
    plant, robot, context = station
    plant.SetPositions(context, q)
    dh = dh_chain(q)
    # Each link frame is DH frame {i-1} turned by q_i (and, for link 5, moved to the wrist centre).
    for i in range(1, 8):
        turn = homogeneous(RotationMatrix.MakeZRotation(q[i - 1]).matrix(), (0, 0, JOINT_FRAME_SHIFT[i - 1]))
        expected = dh[i - 1] @ turn
        X = plant.GetBodyByName(f"wam_link{i}").body_frame().CalcPoseInWorld(context)
        np.testing.assert_allclose(X.GetAsMatrix4(), expected, atol=1e-9)
    # The flange is DH frame 7 (alpha7 = 0, d7 = 0.06); the constant rotation between them is the identity.
    X_WF = plant.GetFrameByName("wam_flange", robot.wam).CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WF.translation(), dh[7][:3, 3], atol=1e-9)
    np.testing.assert_allclose(dh[7][:3, :3].T @ X_WF.rotation().matrix(), np.eye(3), atol=1e-9)


def test_home_is_ready_and_not_singular(station):
    plant, robot, context = station
    assert np.all(WAM_HOME > np.array(POSITION_LOWER) + 0.2) and np.all(WAM_HOME < np.array(POSITION_UPPER) - 0.2)
    plant.SetPositions(context, WAM_HOME)
    flange = plant.GetFrameByName("wam_flange", robot.wam)
    J = plant.CalcJacobianSpatialVelocity(
        context, JacobianWrtVariable.kQDot, flange, np.zeros(3), plant.world_frame(), plant.world_frame()
    )
    assert np.linalg.svd(J, compute_uv=False).min() > 0.1
    R_WG = plant.GetFrameByName(CARD_GRIP_FRAME, robot.hand).CalcPoseInWorld(context).rotation().matrix()
    assert R_WG[:, 2] @ [1, 0, 0] > np.cos(np.radians(5))  # approach toward the fixture (+x)
    assert abs(R_WG[:, 1] @ [0, 0, 1]) > np.cos(np.radians(5))  # card length vertical, like the slot


def test_each_com_lies_in_its_collision_shapes(station):
    plant, _, context = station
    plant.SetPositions(context, WAM_HOME)
    query = plant.get_geometry_query_input_port().Eval(context)
    names = ["wam_base"] + [f"wam_link{i}" for i in range(1, 8)] + HAND_BODIES
    for name in names:
        body = plant.GetBodyByName(name)
        p_WCm = body.EvalPoseInWorld(context) @ body.default_com()
        ids = set(plant.GetCollisionGeometriesForBody(body))
        distances = [d.distance for d in query.ComputeSignedDistanceToPoint(p_WCm, threshold=1.0) if d.id_G in ids]
        assert len(distances) == len(ids) > 0, name
        assert min(distances) <= 0.005, f"{name}: COM {min(distances) * 1e3:.1f} mm outside its shapes"


def test_hand_mass_and_mounting(station):
    plant, robot, context = station
    assert plant.CalcTotalMass(context, [robot.hand]) == pytest.approx(1.2, abs=0.03)
    plant.SetPositions(context, configurations()[2])
    X_WF = plant.GetFrameByName("wam_flange", robot.wam).CalcPoseInWorld(context)
    X_WR = plant.GetFrameByName("hand_root", robot.hand).CalcPoseInWorld(context)
    np.testing.assert_allclose(X_WF.inverse().multiply(X_WR).GetAsMatrix4(), np.eye(4), atol=1e-12)


def test_card_grip_points_away_from_the_palm(station):
    plant, robot, context = station
    grip = plant.GetFrameByName(CARD_GRIP_FRAME, robot.hand)
    assert grip.body().name() == "bhand_palm"
    plant.SetPositions(context, configurations()[3])
    X_WG = grip.CalcPoseInWorld(context)
    X_WL7 = plant.GetBodyByName("wam_link7").EvalPoseInWorld(context)
    np.testing.assert_allclose(X_WG.rotation().col(2), X_WL7.rotation().col(2), atol=1e-12)
    # The whole palm lies behind the card's top edge (z_grip = -20 mm), i.e. card_grip's +z leaves the palm.
    palm = plant.GetBodyByName("bhand_palm")
    inspector = plant.get_geometry_query_input_port().Eval(context).inspector()
    (palm_box,) = plant.GetCollisionGeometriesForBody(palm)
    box = inspector.GetShape(palm_box)
    X_GBox = X_WG.inverse() @ palm.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(palm_box)
    half_size = np.array([box.width(), box.depth(), box.height()]) / 2
    corners = [X_GBox @ (np.array(signs) * half_size) for signs in itertools.product((-1, 1), repeat=3)]
    assert max(corner[2] for corner in corners) < -0.020
    p_GPalmCm = X_WG.inverse() @ palm.EvalPoseInWorld(context) @ palm.default_com()
    assert p_GPalmCm[2] < -0.1


def fingertip_innermost_points_in_grip(plant, robot, context):
    """{finger: innermost point of its distal capsule along the card normal, in card_grip}."""
    inspector = plant.get_geometry_query_input_port().Eval(context).inspector()
    X_GW = plant.GetFrameByName(CARD_GRIP_FRAME, robot.hand).CalcPoseInWorld(context).inverse()
    points = {}
    for k in (1, 2, 3):
        body = plant.GetBodyByName(f"bhand_finger{k}_distal")
        (geometry,) = plant.GetCollisionGeometriesForBody(body)
        capsule = inspector.GetShape(geometry)
        assert isinstance(capsule, Capsule)
        X_GC = X_GW @ body.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(geometry)
        ends = [X_GC @ np.array([0, 0, s * capsule.length() / 2]) for s in (-1, 1)]
        sign = 1 if k < 3 else -1  # F1/F2 on +x, F3 on -x
        end = min(ends, key=lambda p: sign * p[0])
        points[k] = end - sign * np.array([capsule.radius(), 0, 0])
    return points


def test_fingertips_pinch_the_card_f3_against_f1_f2(station):
    plant, robot, context = station
    plant.SetPositions(context, WAM_HOME)
    tips = fingertip_innermost_points_in_grip(plant, robot, context)
    surface = CARD_HALF_THICKNESS + PAD_THICKNESS
    np.testing.assert_allclose(tips[1], [surface, -0.025, 0], atol=1e-9)
    np.testing.assert_allclose(tips[2], [surface, 0.025, 0], atol=1e-9)
    np.testing.assert_allclose(tips[3], [-surface, 0, 0], atol=1e-9)
    # The visual pads fill the gap between each tip and the card face.
    inspector = plant.get_geometry_query_input_port().Eval(context).inspector()
    X_GW = plant.GetFrameByName(CARD_GRIP_FRAME, robot.hand).CalcPoseInWorld(context).inverse()
    for k in (1, 2, 3):
        body = plant.GetBodyByName(f"bhand_finger{k}_distal")
        (pad,) = [g for g in plant.GetVisualGeometriesForBody(body) if "pad" in inspector.GetName(g)]
        box = inspector.GetShape(pad)
        x = (X_GW @ body.EvalPoseInWorld(context) @ inspector.GetPoseInFrame(pad)).translation()[0]
        assert isinstance(box, Box)
        faces = sorted(np.abs([x - box.width() / 2, x + box.width() / 2]))
        np.testing.assert_allclose(faces, [CARD_HALF_THICKNESS, surface], atol=1e-12)
        assert inspector.GetProximityProperties(pad) is None


def test_no_robot_collision_shape_reaches_into_the_card():
    """Every robot collision shape stays at least 1 mm from the card's region around card_grip."""
    plant, robot, _, root_context = build()
    context = plant.GetMyContextFromRoot(root_context)
    X_WG = plant.GetFrameByName(CARD_GRIP_FRAME, robot.hand).CalcPoseInWorld(context)
    # Card region in card_grip: x in +-0.38 mm, y in +-42.8 mm, z in [-20, 34] mm.
    X_WCard = X_WG @ RigidTransform([0, 0, 0.007])

    def add_card_region(plant):
        plant.RegisterCollisionGeometry(
            plant.world_body(), X_WCard, Box(0.76e-3, 85.6e-3, 54e-3), "card_region", CoulombFriction(1.0, 1.0)
        )

    plant, robot, _, root_context = build(add_card_region)
    context = plant.GetMyContextFromRoot(root_context)
    query = plant.get_geometry_query_input_port().Eval(context)
    inspector = query.inspector()
    (card,) = [g for g in inspector.GetAllGeometryIds() if inspector.GetName(g).endswith("card_region")]
    pairs = [p for p in query.ComputeSignedDistancePairwiseClosestPoints(max_distance=10.0) if card in (p.id_A, p.id_B)]
    hand_shapes = {g for name in HAND_BODIES for g in plant.GetCollisionGeometriesForBody(plant.GetBodyByName(name))}
    assert hand_shapes <= {p.id_B if p.id_A == card else p.id_A for p in pairs}
    clearance = min(p.distance for p in pairs)
    assert clearance >= 1e-3, f"{clearance * 1e3:.2f} mm"


def test_bad_arguments_are_rejected():
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, time_step=0.002)
    with pytest.raises(ValueError, match="X_WBase"):
        add_wam_and_hand(plant, Parser(plant), X_WBase=np.eye(4))
    other_plant = MultibodyPlant(0.002)
    with pytest.raises(ValueError, match="parser"):
        add_wam_and_hand(plant, Parser(other_plant))
    other_plant.Finalize()
    with pytest.raises(ValueError, match="finalized"):
        add_wam_and_hand(other_plant, Parser(other_plant))


def test_controller_plant_without_scene_graph_gets_the_same_dynamics(station):
    plant, robot, context = station
    control_plant = MultibodyPlant(0.0)
    control_robot = add_wam_and_hand(control_plant, Parser(control_plant))
    control_plant.Finalize()
    control_context = control_plant.CreateDefaultContext()
    assert control_plant.num_actuators() == 7 and control_plant.num_positions() == 7
    q = configurations()[4]
    plant.SetPositions(context, q)
    control_plant.SetPositions(control_context, q)
    np.testing.assert_allclose(control_plant.CalcMassMatrix(control_context), plant.CalcMassMatrix(context), atol=1e-12)
    hand_mass = plant.CalcTotalMass(context, [robot.hand])
    assert control_plant.CalcTotalMass(control_context, [control_robot.hand]) == hand_mass


def test_package_xml_names_the_package():
    with open(models_package_xml()) as f:
        assert "<name>cardswipe_drake</name>" in f.read()
