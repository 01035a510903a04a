//! MJCF templating: rewrite a base model's XML so that it carries one context.
//!
//! The output is plain MJCF that any MuJoCo loads with the same physics: every context
//! value lives in an attribute (gravity in `<option>`, explicit geom masses, `size`,
//! `fromto`, `friction`, actuator `gear`), never in a post-compile patch.

use quick_xml::events::{BytesStart, Event};
use quick_xml::{Reader, Writer};

/// Set a value, or multiply the base model's value.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Op {
    Set(f64),
    Scale(f64),
}

impl Op {
    fn apply(self, base: f64) -> f64 {
        match self {
            Op::Set(v) => v,
            Op::Scale(f) => base * f,
        }
    }
}

/// One change to the base model.
#[derive(Debug, Clone, PartialEq)]
pub enum Edit {
    /// z component of `<option gravity>` (signed).
    GravityZ(Op),
    /// Total mass of a body through its geoms' explicit `mass` attributes.
    BodyMass { body: String, op: Op },
    /// First `friction` component of the named geoms, or of every geom and default.
    Friction { geoms: Option<Vec<String>>, op: Op },
    /// First `size` component of a geom.
    GeomRadius { geom: String, op: Op },
    /// Length of a `fromto` geom, its start fixed.
    GeomLength { geom: String, op: Op },
    /// First `gear` component of an actuator.
    ActuatorGear { actuator: String, op: Op },
    /// A symmetric `ctrlrange` [−v, v] of an actuator (a scale multiplies both ends).
    ActuatorRange { actuator: String, op: Op },
    /// The `data` of a `<custom><numeric>` element (its first value).
    Numeric { name: String, op: Op },
}

#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct MjcfError(pub String);

const ACTUATOR_TAGS: &[&[u8]] =
    &[b"general", b"motor", b"position", b"velocity", b"cylinder", b"muscle", b"intvelocity", b"damper", b"adhesion"];

fn attr(e: &BytesStart, key: &str) -> Result<Option<String>, MjcfError> {
    for a in e.attributes() {
        let a = a.map_err(|x| MjcfError(format!("malformed attribute: {x}")))?;
        if a.key.as_ref() == key.as_bytes() {
            let v = a.unescape_value().map_err(|x| MjcfError(format!("attribute `{key}`: {x}")))?;
            return Ok(Some(v.into_owned()));
        }
    }
    Ok(None)
}

/// A copy of `e` with `key` set to `value` (replaced in place, or appended).
fn with_attr(e: &BytesStart, key: &str, value: &str) -> Result<BytesStart<'static>, MjcfError> {
    let name = String::from_utf8_lossy(e.name().as_ref()).into_owned();
    let mut out = BytesStart::new(name);
    let mut done = false;
    for a in e.attributes() {
        let a = a.map_err(|x| MjcfError(format!("malformed attribute: {x}")))?;
        let k = String::from_utf8_lossy(a.key.as_ref()).into_owned();
        if k == key {
            out.push_attribute((k.as_str(), value));
            done = true;
        } else {
            let v = a.unescape_value().map_err(|x| MjcfError(format!("attribute `{k}`: {x}")))?;
            out.push_attribute((k.as_str(), v.as_ref()));
        }
    }
    if !done {
        out.push_attribute((key, value));
    }
    Ok(out)
}

fn numbers(s: &str, what: &str) -> Result<Vec<f64>, MjcfError> {
    s.split_whitespace().map(|t| t.parse::<f64>().map_err(|_| MjcfError(format!("{what}: `{t}` is not a number")))).collect()
}

fn join(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x}")).collect::<Vec<_>>().join(" ")
}

/// Where an element sits: its own tag and name, and its parent's.
#[derive(Debug, Clone, Default)]
struct Place {
    tag: String,
    name: Option<String>,
    parent_tag: String,
    parent_name: Option<String>,
}

/// Apply `edits` to `xml`. Every edit must match something in the model.
pub fn rewrite(xml: &str, edits: &[Edit]) -> Result<String, MjcfError> {
    // Read all events once, remembering each element's place in the tree.
    let mut reader = Reader::from_str(xml);
    let mut events: Vec<(Event<'static>, Option<Place>)> = Vec::new();
    let mut stack: Vec<(String, Option<String>)> = Vec::new();
    loop {
        let ev = reader.read_event().map_err(|e| MjcfError(format!("malformed XML at byte {}: {e}", reader.error_position())))?;
        match ev {
            Event::Eof => break,
            Event::Start(ref s) | Event::Empty(ref s) => {
                let tag = String::from_utf8_lossy(s.name().as_ref()).into_owned();
                let name = attr(s, "name")?;
                let (pt, pn) = stack.last().cloned().unwrap_or_default();
                let place = Place { tag: tag.clone(), name: name.clone(), parent_tag: pt, parent_name: pn };
                if matches!(ev, Event::Start(_)) {
                    stack.push((tag, name));
                }
                events.push((ev.into_owned(), Some(place)));
            }
            Event::End(_) => {
                stack.pop();
                events.push((ev.into_owned(), None));
            }
            other => events.push((other.into_owned(), None)),
        }
    }
    if !stack.is_empty() {
        return Err(MjcfError(format!("malformed XML: `<{}>` is never closed", stack.last().unwrap().0)));
    }

    for edit in edits {
        apply(&mut events, edit)?;
    }

    let mut w = Writer::new(Vec::with_capacity(xml.len() + 64));
    for (ev, _) in events {
        w.write_event(ev).map_err(|e| MjcfError(format!("writing XML: {e}")))?;
    }
    String::from_utf8(w.into_inner()).map_err(|e| MjcfError(format!("writing XML: {e}")))
}

type Events = Vec<(Event<'static>, Option<Place>)>;

/// Indices of start/empty elements satisfying `pred`.
fn find(events: &Events, pred: impl Fn(&Place) -> bool) -> Vec<usize> {
    events.iter().enumerate().filter_map(|(i, (_, p))| p.as_ref().filter(|p| pred(p)).map(|_| i)).collect()
}

fn start<'a>(ev: &'a Event<'static>) -> &'a BytesStart<'static> {
    match ev {
        Event::Start(s) | Event::Empty(s) => s,
        _ => unreachable!("places are only recorded for elements"),
    }
}

fn replace(events: &mut Events, i: usize, key: &str, value: &str) -> Result<(), MjcfError> {
    let new = with_attr(start(&events[i].0), key, value)?;
    events[i].0 = match events[i].0 {
        Event::Start(_) => Event::Start(new),
        _ => Event::Empty(new),
    };
    Ok(())
}

/// Change component `k` of a numeric vector attribute; returns (old, new).
fn set_component(events: &mut Events, i: usize, key: &str, k: usize, op: Op, what: &str) -> Result<(f64, f64), MjcfError> {
    let s = attr(start(&events[i].0), key)?.ok_or_else(|| MjcfError(format!("{what} has no `{key}` attribute")))?;
    let mut v = numbers(&s, what)?;
    if v.len() <= k {
        return Err(MjcfError(format!("{what}: `{key}` = \"{s}\" has no component {k}")));
    }
    let old = v[k];
    v[k] = op.apply(old);
    replace(events, i, key, &join(&v))?;
    Ok((old, v[k]))
}

fn one_named(events: &Events, tags: &[&[u8]], name: &str, kind: &str) -> Result<usize, MjcfError> {
    let hits = find(events, |p| tags.contains(&p.tag.as_bytes()) && p.name.as_deref() == Some(name));
    match hits.as_slice() {
        [i] => Ok(*i),
        [] => Err(MjcfError(format!("the base model has no {kind} named `{name}`"))),
        _ => Err(MjcfError(format!("the base model has {} {kind}s named `{name}`", hits.len()))),
    }
}

fn apply(events: &mut Events, edit: &Edit) -> Result<(), MjcfError> {
    match edit {
        Edit::GravityZ(op) => gravity_z(events, *op),
        Edit::BodyMass { body, op } => body_mass(events, body, *op),
        Edit::Friction { geoms: None, op } => {
            let mut n = 0;
            for i in find(events, |p| p.tag == "geom") {
                if attr(start(&events[i].0), "friction")?.is_some() {
                    set_component(events, i, "friction", 0, *op, "<geom>")?;
                    n += 1;
                }
            }
            if n == 0 {
                return Err(MjcfError(
                    "no geom or geom default declares `friction` in the base model: declare it in <default><geom>".into(),
                ));
            }
            Ok(())
        }
        Edit::Friction { geoms: Some(names), op } => {
            for g in names {
                let i = one_named(events, &[b"geom"], g, "geom")?;
                set_component(events, i, "friction", 0, *op, &format!("geom `{g}`"))?;
            }
            Ok(())
        }
        Edit::GeomRadius { geom, op } => {
            let i = one_named(events, &[b"geom"], geom, "geom")?;
            set_component(events, i, "size", 0, *op, &format!("geom `{geom}`")).map(|_| ())
        }
        Edit::GeomLength { geom, op } => geom_length(events, geom, *op),
        Edit::ActuatorGear { actuator, op } => {
            let i = one_named(events, ACTUATOR_TAGS, actuator, "actuator")?;
            if attr(start(&events[i].0), "gear")?.is_none() {
                replace(events, i, "gear", "1")?;
            }
            set_component(events, i, "gear", 0, *op, &format!("actuator `{actuator}`")).map(|_| ())
        }
        Edit::ActuatorRange { actuator, op } => {
            let i = one_named(events, ACTUATOR_TAGS, actuator, "actuator")?;
            let what = format!("actuator `{actuator}`");
            let range = match (op, attr(start(&events[i].0), "ctrlrange")?) {
                (Op::Set(v), _) => [-v, *v],
                (Op::Scale(f), Some(s)) => match numbers(&s, &what)?.as_slice() {
                    [lo, hi] => [lo * f, hi * f],
                    _ => return Err(MjcfError(format!("{what}: `ctrlrange` = \"{s}\" needs 2 numbers"))),
                },
                (Op::Scale(_), None) => return Err(MjcfError(format!("{what} has no `ctrlrange` to scale"))),
            };
            replace(events, i, "ctrlrange", &join(&range))?;
            replace(events, i, "ctrllimited", "true")
        }
        Edit::Numeric { name, op } => {
            let i = one_named(events, &[b"numeric"], name, "custom numeric")?;
            set_component(events, i, "data", 0, *op, &format!("numeric `{name}`")).map(|_| ())
        }
    }
}

/// The z component of every `<option gravity>` (an option without one gets 0 0 z).
fn gravity_z(events: &mut Events, op: Op) -> Result<(), MjcfError> {
    let hits = find(events, |p| p.tag == "option");
    if hits.is_empty() {
        return Err(MjcfError("the base model has no <option> element to carry gravity".into()));
    }
    for i in hits {
        match attr(start(&events[i].0), "gravity")? {
            Some(_) => {
                set_component(events, i, "gravity", 2, op, "<option>")?;
            }
            None => match op {
                Op::Set(z) => replace(events, i, "gravity", &join(&[0.0, 0.0, z]))?,
                Op::Scale(f) => replace(events, i, "gravity", &join(&[0.0, 0.0, -9.81 * f]))?,
            },
        }
    }
    Ok(())
}

/// A body's total mass, carried by its geoms' explicit masses, their ratios kept.
fn body_mass(events: &mut Events, body: &str, op: Op) -> Result<(), MjcfError> {
    one_named(events, &[b"body"], body, "body")?;
    let geoms = find(events, |p| p.tag == "geom" && p.parent_tag == "body" && p.parent_name.as_deref() == Some(body));
    if geoms.is_empty() {
        return Err(MjcfError(format!("body `{body}` has no geoms to carry its mass")));
    }
    let mut masses = Vec::new();
    for &i in &geoms {
        let s = start(&events[i].0);
        let gname = attr(s, "name")?.unwrap_or_else(|| "(unnamed)".into());
        let m = attr(s, "mass")?.ok_or_else(|| {
            MjcfError(format!(
                "geom `{gname}` of body `{body}` has no explicit `mass`: a body_mass target needs explicit geom masses in the base model"
            ))
        })?;
        masses.push(numbers(&m, &format!("geom `{gname}` mass"))?.first().copied().unwrap_or(0.0));
    }
    let total: f64 = masses.iter().sum();
    if total <= 0.0 {
        return Err(MjcfError(format!("body `{body}`'s geom masses sum to {total}")));
    }
    let factor = match op {
        Op::Set(v) => v / total,
        Op::Scale(f) => f,
    };
    // The last geom takes the rounding remainder so the masses sum to the requested
    // value as closely as f64 allows.
    let target = total * factor;
    let mut acc = 0.0;
    for (j, (&i, m)) in geoms.iter().zip(&masses).enumerate() {
        let new = if j + 1 == geoms.len() { target - acc } else { m * factor };
        acc += new;
        replace(events, i, "mass", &format!("{new}"))?;
    }
    Ok(())
}

/// The length of a `fromto` geom: the start stays, the end moves along the axis.
fn geom_length(events: &mut Events, geom: &str, op: Op) -> Result<(), MjcfError> {
    let i = one_named(events, &[b"geom"], geom, "geom")?;
    let what = format!("geom `{geom}`");
    let s =
        attr(start(&events[i].0), "fromto")?.ok_or_else(|| MjcfError(format!("{what} has no `fromto`: a geom_length target needs one")))?;
    let v = numbers(&s, &what)?;
    if v.len() != 6 {
        return Err(MjcfError(format!("{what}: `fromto` = \"{s}\" needs 6 numbers")));
    }
    let d = [v[3] - v[0], v[4] - v[1], v[5] - v[2]];
    let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
    if len == 0.0 {
        return Err(MjcfError(format!("{what}: `fromto` has zero length")));
    }
    let new_len = op.apply(len);
    let end: Vec<f64> = (0..3).map(|k| v[k] + d[k] / len * new_len).collect();
    replace(events, i, "fromto", &join(&[v[0], v[1], v[2], end[0], end[1], end[2]]))
}

#[cfg(test)]
mod tests {
    use super::*;

    const XML: &str = r#"<mujoco><option gravity="0 0 -9.81" timestep="0.01"/>
<default><geom friction=".4 .1 .1"/></default>
<worldbody><geom name="floor" type="plane" size="1 1 1"/>
<body name="b"><geom name="g1" mass="1" size="0.1" fromto="0 0 0 0 0 2"/><geom name="g2" mass="3" size="0.2 0.3" type="capsule"/>
<body name="c"><geom name="g3" mass="5" size="0.1" friction="0.9 0.2 0.3"/></body></body></worldbody>
<actuator><motor name="m" joint="j" ctrlrange="-2 2"/></actuator><custom><numeric name="speed" data="8"/></custom></mujoco>"#;

    fn attr_of(xml: &str, name: &str, key: &str) -> String {
        let re = format!("name=\"{name}\"");
        let at = xml.find(&re).unwrap();
        let tag_start = xml[..at].rfind('<').unwrap();
        let tag_end = at + xml[at..].find('>').unwrap();
        let tag = &xml[tag_start..tag_end];
        let k = tag.find(&format!(" {key}=\"")).unwrap_or_else(|| panic!("{key} in {tag}")) + key.len() + 3;
        tag[k..k + tag[k..].find('"').unwrap()].to_string()
    }

    #[test]
    fn body_mass_rescales_only_direct_geoms_keeping_ratio() {
        let out = rewrite(XML, &[Edit::BodyMass { body: "b".into(), op: Op::Set(8.0) }]).unwrap();
        assert_eq!(attr_of(&out, "g1", "mass"), "2");
        assert_eq!(attr_of(&out, "g2", "mass"), "6");
        assert_eq!(attr_of(&out, "g3", "mass"), "5");
    }

    #[test]
    fn vector_components_and_lengths() {
        let out = rewrite(
            XML,
            &[
                Edit::GravityZ(Op::Set(-2.0)),
                Edit::GeomRadius { geom: "g2".into(), op: Op::Scale(2.0) },
                Edit::GeomLength { geom: "g1".into(), op: Op::Set(5.0) },
                Edit::ActuatorGear { actuator: "m".into(), op: Op::Set(50.0) },
                Edit::Friction { geoms: None, op: Op::Set(0.7) },
                Edit::ActuatorRange { actuator: "m".into(), op: Op::Set(3.5) },
                Edit::Numeric { name: "speed".into(), op: Op::Scale(2.0) },
            ],
        )
        .unwrap();
        assert_eq!(attr_of(&out, "m", "ctrlrange"), "-3.5 3.5");
        assert_eq!(attr_of(&out, "speed", "data"), "16");
        assert!(out.contains(r#"gravity="0 0 -2""#), "{out}");
        assert_eq!(attr_of(&out, "g2", "size"), "0.4 0.3");
        assert_eq!(attr_of(&out, "g1", "fromto"), "0 0 0 0 0 5");
        assert_eq!(attr_of(&out, "m", "gear"), "50");
        assert_eq!(attr_of(&out, "g3", "friction"), "0.7 0.2 0.3");
        assert!(out.contains(r#"<geom friction="0.7 0.1 0.1"/>"#), "{out}");
    }

    #[test]
    fn missing_targets_are_errors() {
        let e = rewrite(XML, &[Edit::GeomRadius { geom: "nope".into(), op: Op::Set(1.0) }]).unwrap_err();
        assert_eq!(e.to_string(), "the base model has no geom named `nope`");
        let xml = XML.replace(r#" mass="3""#, "");
        let e = rewrite(&xml, &[Edit::BodyMass { body: "b".into(), op: Op::Set(1.0) }]).unwrap_err();
        assert!(e.to_string().contains("geom `g2` of body `b` has no explicit `mass`"), "{e}");
        let e = rewrite("<mujoco><worldbody>", &[]).unwrap_err();
        assert!(e.to_string().contains("never closed"), "{e}");
    }
}
