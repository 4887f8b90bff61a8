//! The part of a URDF's text the dynamics import reads, before `urdf-rs` sees it.
//!
//! Kept: `<robot>`, its `<link>`s with their `<inertial>` (`<origin>`, `<mass>`,
//! `<inertia>`), its `<joint>`s with `<origin>`, `<parent>`, `<child>`, `<axis>`, `<limit>`,
//! `<dynamics>` and `<mimic>`. Dropped: comments and every other element with all it
//! contains: `<visual>`, `<collision>` (urdf-rs 0.10 refuses some meshes with `custom:
//! missing field filename`, and the dynamics need no geometry), `<material>`, `<gazebo>`,
//! `<transmission>`, `<safety_controller>`, `<calibration>`, sensors and extensions.
//!
//! Unexpanded xacro is refused, naming the line: an element `<xacro:...>` anywhere outside a
//! comment, or `${...}` / `$(...)` in an attribute of a kept element. Elsewhere (a dropped
//! element, a comment) it changes nothing the import reads, as for Pinocchio's urdfdom,
//! which reads the same elements.

use super::ModelError;
use quick_xml::events::{BytesStart, Event};
use quick_xml::{Reader, Writer};

/// Elements kept below `parent` (`None`: the document's root).
fn kept_below(parent: Option<&[u8]>, name: &[u8]) -> bool {
    let allowed: &[&[u8]] = match parent {
        None => &[b"robot"],
        Some(b"robot") => &[b"link", b"joint"],
        Some(b"link") => &[b"inertial"],
        Some(b"inertial") => &[b"origin", b"mass", b"inertia"],
        Some(b"joint") => &[
            b"origin",
            b"parent",
            b"child",
            b"axis",
            b"limit",
            b"dynamics",
            b"mimic",
        ],
        Some(_) => &[],
    };
    allowed.contains(&name)
}

fn line_at(text: &str, position: u64) -> usize {
    let end = usize::try_from(position)
        .unwrap_or(usize::MAX)
        .min(text.len());
    text.as_bytes()[..end]
        .iter()
        .filter(|&&b| b == b'\n')
        .count()
        + 1
}

/// The text of `urdf` reduced to the elements the dynamics import reads (see the module
/// documentation); `path` labels errors.
pub fn for_dynamics(urdf: &str, path: &str) -> Result<String, ModelError> {
    let error = |line: usize, message: String| ModelError::Urdf {
        path: path.to_string(),
        message: format!("line {line}: {message}"),
    };
    let mut reader = Reader::from_str(urdf);
    let mut writer = Writer::new(Vec::with_capacity(urdf.len()));
    // One entry per open element: its name and whether it is kept.
    let mut open: Vec<(Vec<u8>, bool)> = Vec::new();
    loop {
        let start = reader.buffer_position();
        let event = reader
            .read_event()
            .map_err(|e| error(line_at(urdf, start), format!("not well-formed XML: {e}")))?;
        let parent_kept = open.last().is_none_or(|(_, kept)| *kept);
        let line = || line_at(urdf, start);
        let keep = match &event {
            Event::Start(element) | Event::Empty(element) => {
                let name = element.name().as_ref().to_vec();
                refuse_xacro(&name, line, &error)?;
                let parent = open.last().map(|(n, _)| n.as_slice());
                let kept = parent_kept && kept_below(parent, &name);
                if kept {
                    refuse_xacro_attributes(element, line, &error)?;
                }
                if matches!(event, Event::Start(_)) {
                    open.push((name, kept));
                }
                kept
            }
            Event::End(_) => open.pop().is_some_and(|(_, kept)| kept),
            Event::Text(_) | Event::CData(_) | Event::GeneralRef(_) => {
                parent_kept && !open.is_empty()
            }
            Event::Decl(_) => true,
            Event::Comment(_) | Event::PI(_) | Event::DocType(_) => false,
            Event::Eof => break,
        };
        if keep {
            writer
                .write_event(event)
                .map_err(|e| error(line(), format!("cannot rewrite the element: {e}")))?;
        }
    }
    String::from_utf8(writer.into_inner())
        .map_err(|e| error(0, format!("the rewritten text is not UTF-8: {e}")))
}

fn xacro_hint() -> &'static str {
    "unexpanded xacro: run xacro first (`xacro robot.urdf.xacro > robot.urdf`)"
}

fn refuse_xacro(
    name: &[u8],
    line: impl Fn() -> usize,
    error: &impl Fn(usize, String) -> ModelError,
) -> Result<(), ModelError> {
    if name.starts_with(b"xacro:") {
        return Err(error(
            line(),
            format!(
                "element <{}> is {}",
                String::from_utf8_lossy(name),
                xacro_hint()
            ),
        ));
    }
    Ok(())
}

fn refuse_xacro_attributes(
    element: &BytesStart<'_>,
    line: impl Fn() -> usize,
    error: &impl Fn(usize, String) -> ModelError,
) -> Result<(), ModelError> {
    for attribute in element.attributes().flatten() {
        let value = String::from_utf8_lossy(&attribute.value);
        if value.contains("${") || value.contains("$(") {
            return Err(error(
                line(),
                format!(
                    "<{} {}=\"{value}\"> is {}",
                    String::from_utf8_lossy(element.name().as_ref()),
                    String::from_utf8_lossy(attribute.key.as_ref()),
                    xacro_hint()
                ),
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn drops_geometry_comments_and_extensions_and_keeps_dynamics() {
        let text = r#"<?xml version="1.0"?>
<robot name="r">
  <!-- <link name="ghost"/> ${x} -->
  <material name="grey"><color rgba="1 1 1 1"/></material>
  <link name="a">
    <visual><geometry><mesh/></geometry></visual>
    <collision><geometry><mesh/></geometry></collision>
    <inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>
  </link>
  <gazebo reference="a"><sensor name="${s}"/></gazebo>
  <joint name="j" type="fixed"><parent link="a"/><child link="b"/>
    <safety_controller soft_lower_limit="${-1}"/></joint>
  <link name="b"/>
</robot>"#;
        let out = for_dynamics(text, "r.urdf").unwrap();
        for gone in [
            "ghost",
            "visual",
            "collision",
            "mesh",
            "gazebo",
            "material",
            "safety",
        ] {
            assert!(!out.contains(gone), "{gone} left in:\n{out}");
        }
        let robot = urdf_rs::read_from_string(&out).unwrap();
        assert_eq!(robot.links.len(), 2);
        assert_eq!(robot.links[0].inertial.mass.value, 1.0);
        assert_eq!(robot.joints[0].child.link, "b");
    }

    #[test]
    fn unexpanded_xacro_is_refused_with_its_line() {
        let text = "<robot name=\"r\">\n<link name=\"a\"/>\n<joint name=\"j\" type=\"fixed\">\n<origin xyz=\"${l} 0 0\"/>\n</joint>\n</robot>";
        let err = for_dynamics(text, "r.urdf").unwrap_err().to_string();
        assert!(
            err.starts_with("r.urdf: line 4: <origin xyz=\"${l} 0 0\">"),
            "{err}"
        );
        assert!(err.contains("run xacro first"), "{err}");
        let text =
            "<robot name=\"r\">\n  <xacro:include filename=\"$(find x)/a.xacro\"/>\n</robot>";
        let err = for_dynamics(text, "r.urdf").unwrap_err().to_string();
        assert!(err.contains("line 2: element <xacro:include>"), "{err}");
    }
}
