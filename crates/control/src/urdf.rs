//! Serial chains from URDF robot descriptions.
//!
//! The chain runs from the root link (the one that is no joint's child) to the tip link: the
//! given one, or else the leaf reached through the most moving joints (a ROS-Industrial arm's
//! `tool0` rather than its `base` frame); when two leaves in different branches tie (a
//! gripper's two fingers) the tip must be named. `revolute`, `continuous` and `prismatic`
//! joints move; `fixed` joints fold into the next joint's origin (or the tool transform), and
//! their axis, which URDF ignores, may be absent or zero. Joint origins are `xyz` + `rpy`
//! (fixed-axis roll, pitch, yaw: `R = Rz·Ry·Rx`, as URDF defines); axes default to `1 0 0`;
//! `continuous` joints have no limits (±∞); other moving joints need `<limit lower upper>`.
//! Everything the chain does not pass through is accepted as the specification allows
//! (`floating` and `planar` joints, `mimic` joints — a gripper's fingers —, links without
//! inertia or with `package://` meshes, transmissions, Gazebo tags) and ignored; a `floating`
//! or `planar` joint, or a `mimic` joint, on the chain itself is refused by name.

use std::collections::HashMap;

use binpick_core::{Pose, Real, Translation3, UnitQuaternion, Vector3};

use crate::error::{ControlError, Result};
use crate::kinematics::{Chain, Joint, JointKind};

fn bad(s: impl Into<String>) -> ControlError {
    ControlError::Urdf(s.into())
}

fn floats<const N: usize>(s: Option<&str>, default: [Real; N], what: &str) -> Result<[Real; N]> {
    let Some(s) = s else { return Ok(default) };
    let v: Vec<Real> = s
        .split_whitespace()
        .map(|t| t.parse::<Real>().map_err(|_| bad(format!("{what}: `{t}` is not a number"))))
        .collect::<Result<_>>()?;
    if v.len() != N || v.iter().any(|x| !x.is_finite()) {
        return Err(bad(format!("{what}: expected {N} finite numbers, got `{s}`")));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(&v);
    Ok(out)
}

struct UJoint {
    name: String,
    kind: Option<JointKind>,
    parent: String,
    child: String,
    origin: Pose,
    axis: Vector3,
    limits: [Real; 2],
    /// Why the chain cannot pass through this joint, if it cannot.
    unusable: Option<String>,
}

/// One `<joint>` element, checked (its problems that matter only on the chain kept aside).
fn read_joint(j: roxmltree::Node) -> Result<UJoint> {
    let jname = j.attribute("name").ok_or_else(|| bad("a <joint> without a name"))?.to_string();
    let ty = j.attribute("type").ok_or_else(|| bad(format!("joint `{jname}`: no type")))?;
    let kind = match ty {
        "revolute" | "continuous" => Some(JointKind::Revolute),
        "prismatic" => Some(JointKind::Prismatic),
        "fixed" | "floating" | "planar" => None,
        other => {
            return Err(bad(format!(
                "joint `{jname}`: type `{other}` is not a URDF joint type (revolute, continuous, prismatic, fixed, floating, planar)"
            )))
        }
    };
    // Problems that matter only if the chain passes through this joint.
    let mut unusable = match ty {
        "floating" | "planar" => Some(format!("joint `{jname}`: a {ty} joint on the chain is not supported")),
        _ => None,
    };
    if j.children().any(|n| n.has_tag_name("mimic")) && kind.is_some() {
        unusable = Some(format!("joint `{jname}`: a mimic joint on the chain is not supported (name a tip before it)"));
    }
    let child_of = |tag: &str| -> Result<String> {
        j.children()
            .find(|n| n.has_tag_name(tag))
            .and_then(|n| n.attribute("link"))
            .map(String::from)
            .ok_or_else(|| bad(format!("joint `{jname}`: no <{tag} link=...>")))
    };
    let (parent, child) = (child_of("parent")?, child_of("child")?);
    let origin_el = j.children().find(|n| n.has_tag_name("origin"));
    let xyz =
        floats::<3>(origin_el.and_then(|o| o.attribute("xyz")), [0.0; 3], &format!("joint `{jname}` origin xyz"))?;
    let rpy =
        floats::<3>(origin_el.and_then(|o| o.attribute("rpy")), [0.0; 3], &format!("joint `{jname}` origin rpy"))?;
    let origin = Pose::from_parts(
        Translation3::new(xyz[0], xyz[1], xyz[2]),
        UnitQuaternion::from_euler_angles(rpy[0], rpy[1], rpy[2]),
    );
    let axis_v = floats::<3>(
        j.children().find(|n| n.has_tag_name("axis")).and_then(|a| a.attribute("xyz")),
        [1.0, 0.0, 0.0],
        &format!("joint `{jname}` axis"),
    )?;
    let axis = match Vector3::from(axis_v).try_normalize(1e-12) {
        Some(a) => a,
        // URDF ignores a fixed joint's axis; a moving one needs one.
        None if kind.is_none() => Vector3::x(),
        None => return Err(bad(format!("joint `{jname}`: zero axis"))),
    };
    let limits = if ty == "continuous" || kind.is_none() {
        [Real::NEG_INFINITY, Real::INFINITY]
    } else {
        let l = j
            .children()
            .find(|n| n.has_tag_name("limit"))
            .ok_or_else(|| bad(format!("joint `{jname}`: no <limit>")))?;
        let num = |a: &str| -> Result<Real> {
            l.attribute(a)
                .ok_or_else(|| bad(format!("joint `{jname}`: <limit> has no `{a}`")))?
                .parse::<Real>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| bad(format!("joint `{jname}`: limit `{a}` is not a number")))
        };
        let (lo, hi) = (num("lower")?, num("upper")?);
        if lo > hi {
            return Err(bad(format!("joint `{jname}`: lower limit {lo} above upper {hi}")));
        }
        [lo, hi]
    };
    Ok(UJoint { name: jname, kind, parent, child, origin, axis, limits, unusable })
}

/// Parses a URDF document into the chain from its root to `tip` (or its only leaf).
///
/// # Errors
/// [`ControlError::Urdf`] for malformed XML, a missing attribute, an unknown joint
/// type, a branching tree without `tip`, a tip that is not a link, a cycle.
pub fn chain_from_urdf(text: &str, tip: Option<&str>) -> Result<Chain> {
    let doc = roxmltree::Document::parse(text).map_err(|e| bad(format!("not valid XML: {e}")))?;
    let robot = doc.root_element();
    if robot.tag_name().name() != "robot" {
        return Err(bad(format!("the root element is <{}>, not <robot>", robot.tag_name().name())));
    }
    let name = robot.attribute("name").unwrap_or("robot").to_string();
    let links: Vec<String> = robot
        .children()
        .filter(|n| n.has_tag_name("link"))
        .filter_map(|n| n.attribute("name").map(String::from))
        .collect();
    let joints =
        robot.children().filter(|n| n.has_tag_name("joint")).map(read_joint).collect::<Result<Vec<UJoint>>>()?;
    let by_parent: HashMap<&str, Vec<usize>> = joints.iter().enumerate().fold(HashMap::new(), |mut m, (i, j)| {
        m.entry(j.parent.as_str()).or_default().push(i);
        m
    });
    let children: std::collections::HashSet<&str> = joints.iter().map(|j| j.child.as_str()).collect();
    let roots: Vec<&String> = links.iter().filter(|l| !children.contains(l.as_str())).collect();
    let root = match roots.as_slice() {
        [r] => (*r).clone(),
        [] => return Err(bad("no root link (every link is a joint's child: a cycle?)")),
        many => return Err(bad(format!("{} root links ({:?}); a robot has one", many.len(), many))),
    };
    let leaves: Vec<&String> = links.iter().filter(|l| !by_parent.contains_key(l.as_str())).collect();
    // The path root → a link: walk up from it.
    let by_child: HashMap<&str, usize> = joints.iter().enumerate().map(|(i, j)| (j.child.as_str(), i)).collect();
    let path_to = |link: &str| -> Result<Vec<usize>> {
        let mut path = Vec::new();
        let mut at = link;
        while at != root {
            let &i =
                by_child.get(at).ok_or_else(|| bad(format!("link `{at}` is not connected to the root `{root}`")))?;
            path.push(i);
            at = joints[i].parent.as_str();
            if path.len() > joints.len() {
                return Err(bad("a cycle among the joints"));
            }
        }
        Ok(path)
    };
    let moving = |path: &[usize]| path.iter().filter(|&&i| joints[i].kind.is_some()).count();
    let tip = match tip {
        Some(t) if links.iter().any(|l| l == t) => t.to_string(),
        Some(t) => return Err(bad(format!("tip `{t}` is not a link"))),
        None => {
            // The leaf behind the most moving joints; a tie between branches is ambiguous.
            let mut scored = Vec::new();
            for l in &leaves {
                let p = path_to(l)?;
                scored.push((moving(&p), p.len(), (*l).clone()));
            }
            scored.sort_by(|a, b| (b.0, b.1).cmp(&(a.0, a.1)).then(a.2.cmp(&b.2)));
            match scored.as_slice() {
                [] => return Err(bad("no leaf link")),
                [(m, _, _), (m2, _, _), ..] if m == m2 => {
                    let tied: Vec<&str> = scored.iter().filter(|s| s.0 == *m).map(|s| s.2.as_str()).collect();
                    return Err(bad(format!(
                        "the leaves {tied:?} are each {m} moving joints from the root; name the tip link"
                    )));
                }
                [(_, _, l), ..] => l.clone(),
            }
        }
    };
    let mut path = path_to(&tip)?;
    if let Some(why) = path.iter().find_map(|&i| joints[i].unusable.clone()) {
        return Err(bad(why));
    }
    path.reverse();
    let mut out = Vec::new();
    let mut pending = Pose::identity();
    for i in path {
        let j = &joints[i];
        pending *= j.origin;
        if let Some(kind) = j.kind {
            out.push(Joint {
                name: j.name.clone(),
                origin: pending,
                axis: j.axis,
                kind,
                offset: 0.0,
                limits: j.limits,
            });
            pending = Pose::identity();
        }
    }
    if out.is_empty() {
        return Err(bad("the chain has no moving joint"));
    }
    Ok(Chain { name, base: Pose::identity(), joints: out, tool: pending })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A planar two-link arm (links 1 m and 0.5 m, z axes) with a fixed flange.
    const TWO_LINK: &str = r#"<?xml version="1.0"?>
<robot name="two">
  <link name="base"/><link name="l1"/><link name="l2"/><link name="flange"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/>
    <origin xyz="0 0 0.1" rpy="0 0 0"/><axis xyz="0 0 1"/><limit lower="-3" upper="3" effort="1" velocity="1"/></joint>
  <joint name="j2" type="continuous"><parent link="l1"/><child link="l2"/>
    <origin xyz="1 0 0"/><axis xyz="0 0 1"/></joint>
  <joint name="tool" type="fixed"><parent link="l2"/><child link="flange"/><origin xyz="0.5 0 0"/></joint>
</robot>"#;

    #[test]
    fn a_two_link_arm_from_urdf_matches_its_closed_form() {
        let c = chain_from_urdf(TWO_LINK, None).unwrap();
        assert_eq!(c.dof(), 2);
        let (a, b) = (0.4, -0.9);
        let t = c.fk(&[a, b]).unwrap();
        let x = (a as Real).cos() + 0.5 * (a + b).cos();
        let y = (a as Real).sin() + 0.5 * (a + b).sin();
        assert!((t.translation.x - x).abs() < 1e-12 && (t.translation.y - y).abs() < 1e-12);
        assert!((t.translation.z - 0.1).abs() < 1e-12);
        assert!((t.rotation.angle() - (a + b).abs()).abs() < 1e-12);
        assert!(c.joints[1].limits[1].is_infinite());
    }

    #[test]
    fn bad_descriptions_are_errors() {
        for (text, needle) in [
            ("<robot", "not valid XML"),
            ("<robo name='x'/>", "not <robot>"),
            (&TWO_LINK.replace("continuous", "planar")[..], "not supported"),
            (&TWO_LINK.replace(r#"lower="-3""#, r#"lower="x""#)[..], "not a number"),
            (&TWO_LINK.replace(r#"<origin xyz="1 0 0"/>"#, r#"<origin xyz="1 0"/>"#)[..], "3 finite numbers"),
        ] {
            let e = chain_from_urdf(text, None).unwrap_err().to_string();
            assert!(e.contains(needle), "{e}");
        }
        assert!(chain_from_urdf(TWO_LINK, Some("nowhere")).is_err());
    }
}
