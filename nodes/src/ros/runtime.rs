//! One call that turns argv, the environment and the parameter files into a running ROS 2
//! node: context (domain, loopback-only), node (name, namespace, remaps), declared and
//! validated parameters (settable at run time), rosout logging.

use super::args::RosArgs;
use super::env::RosEnv;
use super::names::NameResolver;
use super::params::{self, Flat, NodeParams};
use super::qos;
use ros2_client::log::LogLevel;
use ros2_client::rosout::{NodeLoggingHandle, RosoutRaw};
use ros2_client::{
    Context, MessageTypeName, Name, Node, NodeName, NodeOptions, ParameterValue, Publisher,
    ServiceMapping, Subscription,
};
use serde::{de::DeserializeOwned, Serialize};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Mutex, RwLock};

/// A node's logger: rosout and stderr, filtered by `--log-level`.
#[derive(Clone)]
pub struct Logger {
    handle: Arc<NodeLoggingHandle>,
    name: String,
    min: LogLevel,
    stdout: bool,
}

impl Logger {
    pub fn log(&self, level: LogLevel, msg: &str) {
        if (level as u8) < (self.min as u8) {
            return;
        }
        if self.stdout {
            let tag = match level {
                LogLevel::Debug => "DEBUG",
                LogLevel::Info => "INFO",
                LogLevel::Warn => "WARN",
                LogLevel::Error => "ERROR",
                LogLevel::Fatal => "FATAL",
            };
            eprintln!("[{tag}] [{}]: {msg}", self.name);
        }
        self.handle.rosout_raw(
            ros2_client::builtin_interfaces::Time::now(),
            level,
            self.handle.base_name(),
            msg,
            file!(),
            "<unknown_func>",
            line!(),
        );
    }
    pub fn info(&self, msg: &str) {
        self.log(LogLevel::Info, msg)
    }
    pub fn warn(&self, msg: &str) {
        self.log(LogLevel::Warn, msg)
    }
    pub fn error(&self, msg: &str) {
        self.log(LogLevel::Error, msg)
    }
    pub fn debug(&self, msg: &str) {
        self.log(LogLevel::Debug, msg)
    }
}

/// A running node with its typed parameters.
pub struct RosNode<P: NodeParams> {
    pub node: Node,
    pub names: NameResolver,
    pub env: RosEnv,
    /// The current parameters (replaced when `ros2 param set` succeeds).
    pub params: Arc<RwLock<P>>,
    /// Counts successful run-time sets (see [`ParamWatch`]).
    generation: Arc<AtomicU64>,
    pub logger: Logger,
    _context: Context,
}

/// What `NODE --help` prints.
fn usage(node: &str, namespace: &str) -> String {
    format!(
        "usage: {node} [--ros-args [-r __node:=NAME] [-r __ns:=NAMESPACE] [-r FROM:=TO] \
         [-p NAME:=VALUE] [--params-file FILE] [--log-level LEVEL]]\n\n\
         The pe_hybrid {node} node (default name {namespace}/{node}). Its parameters, with their \
         defaults and units, are in params/pe_arm.yaml (installed: \
         share/pe_hybrid/params/pe_arm.yaml); `ros2 param list {namespace}/{node}` lists them \
         while it runs. Environment: ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE, \
         ROS_LOCALHOST_ONLY, RMW_IMPLEMENTATION."
    )
}

fn level_of(s: Option<&str>) -> LogLevel {
    match s {
        Some("debug") => LogLevel::Debug,
        Some("warn") => LogLevel::Warn,
        Some("error") => LogLevel::Error,
        Some("fatal") => LogLevel::Fatal,
        _ => LogLevel::Info,
    }
}

/// What a node's arguments resolve to before it starts.
struct Resolved<P> {
    names: NameResolver,
    overrides: Vec<(String, String)>,
    params: P,
    flat: Flat,
}

impl<P: NodeParams> RosNode<P> {
    /// Starts the node from the process's argv and environment. Errors are one line naming
    /// the bad argument, variable, file or parameter. `--help` (or `-h`) before any ROS
    /// argument prints the usage and ends the process with status 0.
    pub fn start(default_node: &str, default_namespace: &str) -> Result<Self, String> {
        let args = RosArgs::parse(std::env::args().skip(1)).map_err(|e| e.to_string())?;
        if args
            .other
            .first()
            .is_some_and(|a| a == "--help" || a == "-h")
        {
            println!("{}", usage(default_node, default_namespace));
            std::process::exit(0);
        }
        if let Some(extra) = args.other.first() {
            return Err(format!(
                "unexpected argument `{extra}` (ROS arguments go after --ros-args)"
            ));
        }
        Self::start_with(default_node, default_namespace, &args)
    }

    /// The parameters the node would start with, from the process's argv, without starting
    /// anything: for what must be done before the DDS participant exists (the real-time
    /// options, which its threads then inherit). `None` where [`Self::start`] would print
    /// the usage or refuse the arguments or parameters: it says why.
    pub fn preload(default_node: &str, default_namespace: &str) -> Option<P> {
        let args = RosArgs::parse(std::env::args().skip(1)).ok()?;
        if !args.other.is_empty() {
            return None;
        }
        Self::resolve(default_node, default_namespace, &args)
            .ok()
            .map(|r| r.params)
    }

    /// The node's names and its parameters (files, then `-p` overrides), from `args`.
    fn resolve(
        default_node: &str,
        default_namespace: &str,
        args: &RosArgs,
    ) -> Result<Resolved<P>, String> {
        let names =
            NameResolver::new(default_node, default_namespace, args).map_err(|e| e.to_string())?;
        let overrides: Vec<(String, String)> = args
            .params_for(&names.node)
            .map(|p| (p.name.clone(), p.value.clone()))
            .collect();
        let fqn = names.fully_qualified_node();
        let (params, flat) = params::load(&args.params_files, &overrides, &fqn, &names.node)
            .map_err(|e| e.to_string())?;
        Ok(Resolved {
            names,
            overrides,
            params,
            flat,
        })
    }

    /// Starts the node from parsed arguments and the process's environment.
    pub fn start_with(
        default_node: &str,
        default_namespace: &str,
        args: &RosArgs,
    ) -> Result<Self, String> {
        let env = RosEnv::from_env().map_err(|e| e.to_string())?;
        Self::start_in(default_node, default_namespace, args, env)
    }

    /// Starts the node from parsed arguments in `env` (its domain and discovery range):
    /// for a program with participants on several domains, or a test that must not touch
    /// the process's environment.
    pub fn start_in(
        default_node: &str,
        default_namespace: &str,
        args: &RosArgs,
        env: RosEnv,
    ) -> Result<Self, String> {
        let Resolved {
            names,
            overrides,
            params: initial,
            flat,
        } = Self::resolve(default_node, default_namespace, args)?;
        let fqn = names.fully_qualified_node();
        let use_sim_time = overrides
            .iter()
            .find(|(k, _)| k == "use_sim_time")
            .map(|(_, v)| v.trim() == "true" || v.trim() == "True")
            .unwrap_or(false);

        let shared = Arc::new(RwLock::new(initial));
        let generation = Arc::new(AtomicU64::new(0));
        let flat = Arc::new(Mutex::new(flat));
        let mut options = NodeOptions::new()
            .enable_rosout(args.rosout_logs)
            .declare_parameter("use_sim_time", ParameterValue::Boolean(use_sim_time));
        for (k, v) in flat.lock().expect("fresh mutex").iter() {
            if let Some(pv) = params::to_parameter_value(v) {
                options = options.declare_parameter(k, pv);
            }
        }
        let candidate = |flat: &Mutex<Flat>,
                         current: &RwLock<P>,
                         name: &str,
                         value: &ParameterValue|
         -> Result<(Flat, P), String> {
            let mut f = flat
                .lock()
                .map_err(|_| "parameter store poisoned".to_string())?
                .clone();
            params::overlay(&mut f, name, params::from_parameter_value(value), "")
                .map_err(|e| e.to_string())?;
            let p = params::build::<P>(&f).map_err(|e| e.to_string())?;
            let old = current
                .read()
                .map_err(|_| "parameters poisoned".to_string())?;
            params::check_runtime_change(&*old, &p)?;
            Ok((f, p))
        };
        let (vflat, vparams) = (Arc::clone(&flat), Arc::clone(&shared));
        let options = options.parameter_validator(Box::new(move |name, value| {
            candidate(&vflat, &vparams, name, value).map(|_| ())
        }));
        let (sflat, sparams, sgen) = (
            Arc::clone(&flat),
            Arc::clone(&shared),
            Arc::clone(&generation),
        );
        let options = options.parameter_set_action(Box::new(move |name, value| {
            let (f, p) = candidate(&sflat, &sparams, name, value)?;
            *sflat
                .lock()
                .map_err(|_| "parameter store poisoned".to_string())? = f;
            *sparams
                .write()
                .map_err(|_| "parameters poisoned".to_string())? = p;
            sgen.fetch_add(1, Ordering::Release);
            Ok(())
        }));

        let context = env.context()?;
        let node_name = NodeName::new(&names.namespace, &names.node)
            .map_err(|e| format!("node name: {e:?}"))?;
        let node = context
            .new_node(node_name, options)
            .map_err(|e| format!("cannot create node {fqn}: {e:?}"))?;
        let logger = Logger {
            handle: Arc::new(node.logging_handle()),
            name: fqn,
            min: level_of(args.log_level.as_deref()),
            stdout: args.stdout_logs,
        };
        Ok(Self {
            node,
            names,
            env,
            params: shared,
            generation,
            logger,
            _context: context,
        })
    }

    /// A snapshot of the current parameters.
    pub fn params(&self) -> P {
        snapshot(&self.params)
    }

    /// A watch on the parameters for a loop: it clones them only when a set succeeded.
    pub fn param_watch(&self) -> ParamWatch<P> {
        ParamWatch {
            params: Arc::clone(&self.params),
            generation: Arc::clone(&self.generation),
            seen: self.generation.load(Ordering::Acquire),
        }
    }

    fn name(&self, name: &str) -> Result<Name, String> {
        let abs = self.names.resolve(name).map_err(|e| e.to_string())?;
        Name::parse(&abs).map_err(|e| format!("name {abs}: {e:?}"))
    }

    /// The DDS topic for `name` (resolved and remapped) of type `M`.
    fn topic<M: pe_hybrid_msgs::RosType>(
        &self,
        name: &str,
        qos: &ros2_client::QosProfile,
    ) -> Result<(ros2_client::dds::rustdds::Topic, Name), String> {
        let n = self.name(name)?;
        let topic = self
            .node
            .create_topic(&n, type_name::<M>(), qos)
            .map_err(|e| format!("topic {n}: {e:?}"))?;
        Ok((topic, n))
    }

    /// A publisher on `name` (resolved and remapped) of type `M`.
    pub fn publisher<M: Serialize + pe_hybrid_msgs::RosType>(
        &mut self,
        name: &str,
        qos: ros2_client::QosProfile,
    ) -> Result<Publisher<M>, String> {
        let (topic, n) = self.topic::<M>(name, &qos)?;
        self.node
            .create_publisher(&topic, Some(qos))
            .map_err(|e| format!("publisher {n}: {e:?}"))
    }

    /// A subscription on `name` of type `M`.
    pub fn subscription<M: DeserializeOwned + pe_hybrid_msgs::RosType + 'static>(
        &mut self,
        name: &str,
        qos: ros2_client::QosProfile,
    ) -> Result<Subscription<M>, String> {
        let (topic, n) = self.topic::<M>(name, &qos)?;
        self.node
            .create_subscription(&topic, Some(qos))
            .map_err(|e| format!("subscription {n}: {e:?}"))
    }

    /// A service server on `name`.
    pub fn server<Req, Resp>(
        &mut self,
        name: &str,
        service_type: &ros2_client::ServiceTypeName,
    ) -> Result<ros2_client::Server<Req, Resp>, String>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let n = self.name(name)?;
        let mapping = self.env.service_mapping();
        self.node
            .create_server::<Req, Resp>(mapping, &n, service_type, qos::services(), qos::services())
            .map_err(|e| format!("service {n}: {e:?}"))
    }

    /// An action server on `name`, with ROS 2's QoS for actions: reliable services, reliable
    /// feedback, and a transient-local status (rclpy's clients subscribe to it so).
    pub fn action_server<G, R, F>(
        &mut self,
        name: &str,
        action_type: &ros2_client::ActionTypeName,
    ) -> Result<ros2_client::action::ActionServer<G, R, F>, String>
    where
        G: ros2_client::Message + Clone + 'static,
        R: ros2_client::Message + Clone + 'static,
        F: ros2_client::Message + 'static,
    {
        let n = self.name(name)?;
        let mapping = self.env.service_mapping();
        let q = ros2_client::action::ActionServerQosPolicies {
            goal_service: qos::services(),
            result_service: qos::services(),
            cancel_service: qos::services(),
            feedback_publisher: qos::action_feedback(),
            status_publisher: qos::action_status(),
        };
        self.node
            .create_action_server::<G, R, F>(mapping, &n, action_type, q)
            .map_err(|e| format!("action {n}: {e:?}"))
    }

    /// An action client on `name` (the QoS of [`Self::action_server`]).
    pub fn action_client<G, R, F>(
        &mut self,
        name: &str,
        action_type: &ros2_client::ActionTypeName,
    ) -> Result<ros2_client::action::ActionClient<G, R, F>, String>
    where
        G: ros2_client::Message + Clone + 'static,
        R: ros2_client::Message + Clone + 'static,
        F: ros2_client::Message + 'static,
    {
        let n = self.name(name)?;
        let mapping = self.env.service_mapping();
        let q = ros2_client::action::ActionClientQosPolicies {
            goal_service: qos::services(),
            result_service: qos::services(),
            cancel_service: qos::services(),
            feedback_subscription: qos::action_feedback(),
            status_subscription: qos::action_status(),
        };
        self.node
            .create_action_client::<G, R, F>(mapping, &n, action_type, q)
            .map_err(|e| format!("action client {n}: {e:?}"))
    }

    /// A service client on `name`.
    pub fn client<Req, Resp>(
        &mut self,
        name: &str,
        service_type: &ros2_client::ServiceTypeName,
    ) -> Result<ros2_client::Client<Req, Resp>, String>
    where
        Req: ros2_client::Message + Clone + 'static,
        Resp: ros2_client::Message + 'static,
    {
        let n = self.name(name)?;
        let mapping: ServiceMapping = self.env.service_mapping();
        self.node
            .create_client::<Req, Resp>(mapping, &n, service_type, qos::services(), qos::services())
            .map_err(|e| format!("service client {n}: {e:?}"))
    }

    /// Starts the spinner (parameter services, graph) on the tokio runtime.
    pub fn spin(&mut self) -> Result<(), String> {
        let spinner = self.node.spinner().map_err(|e| format!("spinner: {e:?}"))?;
        let logger = self.logger.clone();
        tokio::spawn(async move {
            if let Err(e) = spinner.spin().await {
                logger.error(&format!("spinner stopped: {e:?}"));
            }
        });
        Ok(())
    }

    /// The `/diagnostics` reporter of this node.
    pub fn diagnostics(&mut self) -> Result<super::diagnostics::Diagnostics, String> {
        let p =
            self.publisher::<pe_hybrid_msgs::DiagnosticArray>("/diagnostics", qos::reliable(10))?;
        Ok(super::diagnostics::Diagnostics::new(
            p,
            &self.names.fully_qualified_node(),
        ))
    }
}

/// The parameters as a control loop sees them: [`ParamWatch::changed`] is one atomic load per
/// step, and a clone only after `ros2 param set`.
pub struct ParamWatch<P> {
    params: Arc<RwLock<P>>,
    generation: Arc<AtomicU64>,
    seen: u64,
}

impl<P: Clone> ParamWatch<P> {
    /// The new parameters if a set succeeded since the last call.
    pub fn changed(&mut self) -> Option<P> {
        let g = self.generation.load(Ordering::Acquire);
        if g == self.seen {
            return None;
        }
        self.seen = g;
        Some(snapshot(&self.params))
    }
}

/// The parameters in force. They are only ever replaced whole, once validated, under the
/// write lock, so a lock poisoned by a panic elsewhere still holds the last validated set:
/// that set is used, never the defaults.
fn snapshot<P: Clone>(params: &RwLock<P>) -> P {
    params
        .read()
        .unwrap_or_else(std::sync::PoisonError::into_inner)
        .clone()
}

/// The type name of `M`, with its RIHS01 type hash where the suite knows the type's
/// definition (every type it publishes): the writers and readers then announce
/// `typehash=RIHS01_...;` in USER_DATA, as ROS 2 Jazzy's RMWs do.
pub fn type_name<M: pe_hybrid_msgs::RosType>() -> MessageTypeName {
    let plain = M::type_name();
    match crate::bag::typehash::rihs01(&format!("{}/msg/{}", M::PACKAGE, M::NAME)) {
        Ok(hash) => plain.clone().with_type_hash(&hash).unwrap_or(plain),
        Err(_) => plain,
    }
}
