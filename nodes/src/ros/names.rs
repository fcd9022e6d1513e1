//! ROS 2 name resolution: relative names under the node's namespace, `~` under the node
//! itself, and `-r` remapping, always ending in an absolute name (ros2-client turns a
//! relative name in the root namespace into `rt//x`).

use super::args::RosArgs;

/// The node's identity and remapping rules.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NameResolver {
    pub namespace: String,
    pub node: String,
    remaps: Vec<(String, String)>,
}

/// A name that is not a valid ROS 2 name.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("invalid ROS name `{name}`: {reason}")]
pub struct NameError {
    pub name: String,
    pub reason: &'static str,
}

fn valid_token(t: &str) -> bool {
    let mut c = t.chars();
    matches!(c.next(), Some(ch) if ch.is_ascii_alphabetic() || ch == '_')
        && c.all(|ch| ch.is_ascii_alphanumeric() || ch == '_')
        && !t.contains("__")
}

/// Checks an absolute name `/a/b/c`.
pub fn check_absolute(name: &str) -> Result<(), NameError> {
    let err = |reason| NameError {
        name: name.to_string(),
        reason,
    };
    if name == "/" {
        return Ok(());
    }
    let rest = name
        .strip_prefix('/')
        .ok_or_else(|| err("must start with `/`"))?;
    if rest.split('/').all(valid_token) {
        Ok(())
    } else {
        Err(err("each part must be [A-Za-z_][A-Za-z0-9_]* without `__`"))
    }
}

impl NameResolver {
    /// The node's name and namespace (`__node`/`__ns` override the defaults).
    pub fn new(
        default_node: &str,
        default_namespace: &str,
        args: &RosArgs,
    ) -> Result<Self, NameError> {
        let node = args
            .node_name
            .clone()
            .unwrap_or_else(|| default_node.to_string());
        let mut namespace = args
            .namespace
            .clone()
            .unwrap_or_else(|| default_namespace.to_string());
        if !namespace.starts_with('/') {
            namespace = format!("/{namespace}");
        }
        if namespace.len() > 1 && namespace.ends_with('/') {
            namespace.pop();
        }
        check_absolute(&namespace)?;
        if !valid_token(&node) {
            return Err(NameError {
                name: node,
                reason: "a node name must be [A-Za-z_][A-Za-z0-9_]*",
            });
        }
        let mut r = Self {
            namespace,
            node: node.clone(),
            remaps: vec![],
        };
        for rule in args.remaps_for(&node) {
            let from = r.expand(&rule.from)?;
            let to = r.expand(&rule.to)?;
            r.remaps.push((from, to));
        }
        Ok(r)
    }

    /// The fully qualified node name.
    pub fn fully_qualified_node(&self) -> String {
        if self.namespace == "/" {
            format!("/{}", self.node)
        } else {
            format!("{}/{}", self.namespace, self.node)
        }
    }

    fn expand(&self, name: &str) -> Result<String, NameError> {
        let abs = if let Some(rest) = name.strip_prefix('~') {
            format!("{}{}", self.fully_qualified_node(), rest)
        } else if name.starts_with('/') {
            name.to_string()
        } else if self.namespace == "/" {
            format!("/{name}")
        } else {
            format!("{}/{name}", self.namespace)
        };
        check_absolute(&abs)?;
        Ok(abs)
    }

    /// Resolves `name` (relative, `~/private` or absolute), then applies the remaps.
    pub fn resolve(&self, name: &str) -> Result<String, NameError> {
        let abs = self.expand(name)?;
        Ok(self
            .remaps
            .iter()
            .find(|(from, _)| *from == abs)
            .map(|(_, to)| to.clone())
            .unwrap_or(abs))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(s: &str) -> RosArgs {
        RosArgs::parse(s.split_whitespace().map(String::from)).unwrap()
    }

    #[test]
    fn resolution_and_remapping() {
        let r = NameResolver::new("planner", "/pe_arm", &args("")).unwrap();
        assert_eq!(r.resolve("~/plan").unwrap(), "/pe_arm/planner/plan");
        assert_eq!(r.resolve("joint_states").unwrap(), "/pe_arm/joint_states");
        assert_eq!(r.resolve("/clock").unwrap(), "/clock");
        let r = NameResolver::new(
            "planner",
            "/pe_arm",
            &args("--ros-args -r __ns:=/left -r __node:=p2 -r joint_states:=/sim/js -r ~/plan:=/plan_it -r other:x:=/y"),
        )
        .unwrap();
        assert_eq!(r.fully_qualified_node(), "/left/p2");
        assert_eq!(r.resolve("joint_states").unwrap(), "/sim/js");
        assert_eq!(r.resolve("/left/joint_states").unwrap(), "/sim/js");
        assert_eq!(r.resolve("~/plan").unwrap(), "/plan_it");
        assert_eq!(r.resolve("x").unwrap(), "/left/x");
        let root = NameResolver::new("n", "/", &args("")).unwrap();
        assert_eq!(root.resolve("x").unwrap(), "/x");
        assert!(root.resolve("bad name").is_err());
        assert!(NameResolver::new("9x", "/", &args("")).is_err());
    }
}
