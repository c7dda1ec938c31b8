//! The ROS 1 transport: roslibrust's native client (XML-RPC to the master, TCPROS to peers;
//! no roscpp), the generated message types ([`crate::msgs`]), and the conversions between them
//! and the pure core. Nothing here decides anything.

use crate::msgs::dynamic_reconfigure as dr;
use crate::msgs::{geometry_msgs, nav_msgs, sensor_msgs, std_msgs};
use crate::observe::{OdomInput, PlanInput, RosPose};
use crate::reconfigure::{Server, Value, Values};
use crate::scan::ScanInput;
use roslibrust::codegen::integral_types::Time;
pub use roslibrust::ros1::{NodeHandle, Publisher, ServiceClient, ServiceServer, Subscriber};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant, SystemTime};

/// What failed talking to ROS.
#[derive(Debug, thiserror::Error)]
pub enum TransportError {
    #[error(
        "ROS_MASTER_URI is not set: export ROS_MASTER_URI=http://HOST:11311 (and ROS_IP or ROS_HOSTNAME if this machine's name does not resolve), as for any ROS node"
    )]
    NoMaster,
    #[error("{what}: {message}")]
    Ros { what: String, message: String },
    #[error("{what}: no answer within {timeout_s} s")]
    Timeout { what: String, timeout_s: f64 },
}

fn ros_err(what: impl Into<String>) -> impl FnOnce(String) -> TransportError {
    let what = what.into();
    move |message| TransportError::Ros { what, message }
}

/// A node registered with the master named by ROS_MASTER_URI; its own address follows ROS_IP /
/// ROS_HOSTNAME as roscpp's does.
pub async fn connect(node_name: &str) -> Result<NodeHandle, TransportError> {
    let master = std::env::var("ROS_MASTER_URI").map_err(|_| TransportError::NoMaster)?;
    NodeHandle::new(&master, node_name)
        .await
        .map_err(|e| ros_err(format!("registering node /{node_name} with the master at {master}"))(e.to_string()))
}

/// A header stamped with the wall clock (the ROS time of a node without /use_sim_time).
pub fn header(frame_id: &str, seq: u32, now: SystemTime) -> std_msgs::Header {
    let d = now.duration_since(SystemTime::UNIX_EPOCH).unwrap_or_default();
    std_msgs::Header {
        seq,
        stamp: Time { secs: d.as_secs().min(i32::MAX as u64) as i32, nsecs: d.subsec_nanos() as i32 },
        frame_id: frame_id.into(),
    }
}

pub fn pose_msg(x: f64, y: f64, yaw: f64) -> geometry_msgs::Pose {
    let q = crate::observe::quaternion(yaw);
    geometry_msgs::Pose {
        position: geometry_msgs::Point { x, y, z: 0.0 },
        orientation: geometry_msgs::Quaternion { x: q[0], y: q[1], z: q[2], w: q[3] },
    }
}

pub fn ros_pose(p: &geometry_msgs::Pose) -> RosPose {
    let o = &p.orientation;
    RosPose { x: p.position.x, y: p.position.y, q: [o.x, o.y, o.z, o.w] }
}

pub fn scan_input(m: &sensor_msgs::LaserScan) -> ScanInput<'_> {
    ScanInput {
        angle_min: m.angle_min,
        angle_max: m.angle_max,
        angle_increment: m.angle_increment,
        range_min: m.range_min,
        range_max: m.range_max,
        ranges: &m.ranges,
    }
}

/// A path's poses, ready for [`PlanInput`].
pub fn path_poses(m: &nav_msgs::Path) -> Vec<RosPose> {
    m.poses.iter().map(|p| ros_pose(&p.pose)).collect()
}

pub fn plan_input<'a>(m: &'a nav_msgs::Path, poses: &'a [RosPose]) -> PlanInput<'a> {
    PlanInput { frame_id: &m.header.frame_id, poses }
}

pub fn odom_input(m: &nav_msgs::Odometry) -> OdomInput<'_> {
    OdomInput {
        frame_id: &m.header.frame_id,
        pose: ros_pose(&m.pose.pose),
        v: m.twist.twist.linear.x,
        w: m.twist.twist.angular.z,
    }
}

/// The one group every description here has, as C++ servers name it.
fn default_group_state() -> dr::GroupState {
    dr::GroupState { name: "Default".into(), state: true, id: 0, parent: 0 }
}

/// A Config message for `values`.
pub fn config_msg(values: &Values) -> dr::Config {
    let mut c = dr::Config { groups: vec![default_group_state()], ..Default::default() };
    for (name, v) in values {
        match *v {
            Value::Bool(value) => c.bools.push(dr::BoolParameter { name: name.clone(), value }),
            Value::Int(value) => c.ints.push(dr::IntParameter { name: name.clone(), value }),
            Value::Double(value) => c.doubles.push(dr::DoubleParameter { name: name.clone(), value }),
        }
    }
    c
}

/// The values of a Config message (strings are not used by any server here and are dropped).
pub fn values_of(c: &dr::Config) -> Values {
    let mut v = Values::new();
    v.extend(c.bools.iter().map(|p| (p.name.clone(), Value::Bool(p.value))));
    v.extend(c.ints.iter().map(|p| (p.name.clone(), Value::Int(p.value))));
    v.extend(c.doubles.iter().map(|p| (p.name.clone(), Value::Double(p.value))));
    v
}

/// The ConfigDescription a server publishes, latched, on `parameter_descriptions`.
pub fn description_msg(server: &Server) -> dr::ConfigDescription {
    let (min, max, dflt) = server.bounds();
    let parameters = server
        .params
        .iter()
        .map(|p| dr::ParamDescription {
            name: p.name.clone(),
            r#type: p.kind.ros_name().into(),
            level: 0,
            description: p.description.clone(),
            edit_method: String::new(),
        })
        .collect();
    dr::ConfigDescription {
        groups: vec![dr::Group { name: "Default".into(), r#type: String::new(), parameters, parent: 0, id: 0 }],
        max: config_msg(&max),
        min: config_msg(&min),
        dflt: config_msg(&dflt),
    }
}

/// A served parameter change, for the owner of the stack to apply.
#[derive(Clone, Debug)]
pub struct Change {
    /// The server's namespace (…/TrajectoryPlannerROS).
    pub namespace: String,
    /// Names whose value changed (empty: the request changed nothing).
    pub changed: Vec<String>,
    /// The configuration in force after the request.
    pub config: Values,
}

/// A dynamic_reconfigure server: `<ns>/set_parameters` answered with ROS's semantics
/// ([`Server::apply`]), `<ns>/parameter_descriptions` and `<ns>/parameter_updates` latched.
pub struct ReconfigureServer {
    pub namespace: String,
    pub state: Arc<Mutex<Server>>,
    updates: Publisher<dr::Config>,
    _descriptions: Publisher<dr::ConfigDescription>,
    _service: ServiceServer,
}

impl ReconfigureServer {
    /// Serves `server` under `namespace`; each request is also sent to `changes`.
    pub async fn serve(
        nh: &NodeHandle,
        namespace: &str,
        server: Server,
        changes: std::sync::mpsc::Sender<Change>,
    ) -> Result<ReconfigureServer, TransportError> {
        let descriptions = nh
            .advertise::<dr::ConfigDescription>(&format!("{namespace}/parameter_descriptions"), 1, true)
            .await
            .map_err(|e| ros_err(format!("advertising {namespace}/parameter_descriptions"))(e.to_string()))?;
        let updates = nh
            .advertise::<dr::Config>(&format!("{namespace}/parameter_updates"), 10, true)
            .await
            .map_err(|e| ros_err(format!("advertising {namespace}/parameter_updates"))(e.to_string()))?;
        descriptions
            .publish(&description_msg(&server))
            .await
            .map_err(|e| ros_err(format!("publishing {namespace}/parameter_descriptions"))(e.to_string()))?;
        updates
            .publish(&config_msg(&server.config()))
            .await
            .map_err(|e| ros_err(format!("publishing {namespace}/parameter_updates"))(e.to_string()))?;
        let state = Arc::new(Mutex::new(server));
        let (served, ns) = (state.clone(), namespace.to_string());
        let changes = Mutex::new(changes);
        let service = nh
            .advertise_service::<dr::Reconfigure, _>(
                &format!("{namespace}/set_parameters"),
                move |request: dr::ReconfigureRequest| {
                    let mut server =
                        served.lock().map_err(|_| roslibrust::ServiceError::msg("server state poisoned"))?;
                    let (config, changed) = server.apply(&values_of(&request.config));
                    let change = Change { namespace: ns.clone(), changed, config: config.clone() };
                    if let Ok(tx) = changes.lock() {
                        let _ = tx.send(change);
                    }
                    Ok(dr::ReconfigureResponse { config: config_msg(&config) })
                },
            )
            .await
            .map_err(|e| ros_err(format!("advertising {namespace}/set_parameters"))(e.to_string()))?;
        Ok(ReconfigureServer {
            namespace: namespace.into(),
            state,
            updates,
            _descriptions: descriptions,
            _service: service,
        })
    }

    /// Publishes the configuration in force on `parameter_updates` (after a change).
    pub async fn publish_update(&self, config: &Values) -> Result<(), TransportError> {
        self.updates
            .publish(&config_msg(config))
            .await
            .map_err(|e| ros_err(format!("publishing {}/parameter_updates", self.namespace))(e.to_string()))
    }
}

/// A Reconfigure client that (re)connects on demand, so a server that is not up yet or has
/// restarted costs one failed call, not the node.
pub struct ReconfigureClient {
    pub service: String,
    timeout: Duration,
    client: Option<ServiceClient<dr::Reconfigure>>,
}

impl ReconfigureClient {
    pub fn new(service: &str, timeout_s: f64) -> ReconfigureClient {
        ReconfigureClient { service: service.into(), timeout: Duration::from_secs_f64(timeout_s), client: None }
    }

    /// Sends `values`; the server's configuration in force comes back.
    pub async fn call(&mut self, nh: &NodeHandle, values: &Values) -> Result<Values, TransportError> {
        let timeout_s = self.timeout.as_secs_f64();
        let what = format!("calling {}", self.service);
        let client = match self.client.take() {
            Some(c) => c,
            None => tokio::time::timeout(self.timeout, nh.service_client::<dr::Reconfigure>(&self.service))
                .await
                .map_err(|_| TransportError::Timeout { what: what.clone(), timeout_s })?
                .map_err(|e| ros_err(what.clone())(e.to_string()))?,
        };
        let request = dr::ReconfigureRequest { config: config_msg(values) };
        let response = tokio::time::timeout(self.timeout, client.call(&request))
            .await
            .map_err(|_| TransportError::Timeout { what: what.clone(), timeout_s })?
            .map_err(|e| ros_err(what.clone())(e.to_string()))?;
        self.client = Some(client);
        Ok(values_of(&response.config))
    }
}

/// The latest message of a topic and when it arrived.
pub type Slot<T> = Arc<Mutex<Option<(T, Instant)>>>;

/// Keeps `slot` holding the newest message of `subscriber`; a message that cannot be decoded
/// is reported on `errors` (once per run of bad messages) and skipped.
pub fn keep_latest<T>(
    topic: &str,
    mut subscriber: Subscriber<T>,
    slot: Slot<T>,
    errors: std::sync::mpsc::Sender<String>,
) where
    T: roslibrust::RosMessageType,
{
    let topic = topic.to_string();
    tokio::spawn(async move {
        let mut failing = false;
        while let Some(next) = subscriber.next().await {
            match next {
                Ok(msg) => {
                    failing = false;
                    if let Ok(mut s) = slot.lock() {
                        *s = Some((msg, Instant::now()));
                    }
                }
                Err(e) => {
                    if !failing {
                        let _ = errors.send(format!("a message on {topic} could not be read: {e}"));
                    }
                    failing = true;
                }
            }
        }
    });
}
