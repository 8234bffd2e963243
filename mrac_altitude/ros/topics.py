"""
Topic names, frames and types of the loop (ROS-free, shared by nodes and bag tools).

Names are relative, so a namespace moves the whole loop; the two global ones
stay global.
"""

STATE = 'state'
SETPOINT = 'altitude_setpoint'
THRUST_BASELINE = 'thrust/baseline'
THRUST_ADAPTIVE = 'thrust/adaptive'
THRUST_TOTAL = 'thrust/total'
THRUST_COMMAND = 'thrust/command'
THRUST_COMMAND_NORMALISED = 'thrust/command_normalised'
"""u_b + u_a through the thrust curve (core.thrust_curve), 0..1 in force.z; stamped like
every loop topic, the type of thrust/command, so a bridge forwards either."""
REFERENCE = 'augmenter/reference'
DISTURBANCE_ESTIMATE = 'augmenter/disturbance_estimate'
WEIGHTS = 'augmenter/weights'
ADAPTATION_ENABLED = 'augmenter/adaptation_enabled'
PLANT_MASS = 'plant/mass'
PLANT_DISTURBANCE = 'plant/disturbance'
PLANT_APPLIED_ANSWER = 'plant/applied_answer'
DIAGNOSTICS = '/diagnostics'
CLOCK = '/clock'
RECORDER_READY = 'recorder/ready'
SENSOR_IMU = 'sensors/imu'
"""sensor_msgs/Imu: the vertical specific force (m/s^2, up, body-level ENU: +g at rest)."""
SENSOR_ALTITUDE = 'sensors/altitude_pose'
"""geometry_msgs/PoseStamped: the motion capture's position; position.z the altitude (m)."""
PLANT_STATE = 'plant/state'
"""nav_msgs/Odometry: the true state (ground truth) while the estimator publishes state."""

WORLD_FRAME = 'odom'
BODY_FRAME = 'base_link'


TOPIC_TYPES = {
    STATE: 'nav_msgs/msg/Odometry',
    SETPOINT: 'geometry_msgs/msg/PointStamped',
    THRUST_BASELINE: 'geometry_msgs/msg/WrenchStamped',
    THRUST_ADAPTIVE: 'geometry_msgs/msg/WrenchStamped',
    THRUST_TOTAL: 'geometry_msgs/msg/WrenchStamped',
    THRUST_COMMAND: 'geometry_msgs/msg/WrenchStamped',
    THRUST_COMMAND_NORMALISED: 'geometry_msgs/msg/WrenchStamped',
    REFERENCE: 'nav_msgs/msg/Odometry',
    DISTURBANCE_ESTIMATE: 'geometry_msgs/msg/WrenchStamped',
    WEIGHTS: 'std_msgs/msg/Float64MultiArray',
    ADAPTATION_ENABLED: 'std_msgs/msg/Bool',
    PLANT_MASS: 'std_msgs/msg/Float64',
    PLANT_DISTURBANCE: 'geometry_msgs/msg/WrenchStamped',
    PLANT_APPLIED_ANSWER: 'sensor_msgs/msg/TimeReference',
    DIAGNOSTICS: 'diagnostic_msgs/msg/DiagnosticArray',
}
"""Every topic of the interface and its type (what the recorder takes by default)."""

SENSOR_TOPIC_TYPES = {
    SENSOR_IMU: 'sensor_msgs/msg/Imu',
    SENSOR_ALTITUDE: 'geometry_msgs/msg/PoseStamped',
    PLANT_STATE: 'nav_msgs/msg/Odometry',
}
"""What the plant publishes for the estimator (a scenario with a state filter); record them
with the recorder's ``topics`` parameter."""
