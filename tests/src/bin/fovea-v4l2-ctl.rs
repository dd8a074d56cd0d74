//! `fovea-v4l2-ctl DEVICE [NAME=VALUE]...`: sets V4L2 controls by their names (a menu control by
//! an item's name or index, an integer or boolean control by number) through the `v4l` crate,
//! and lists every control with its value when given none. The emulated-hardware scenarios
//! use it to give vivid a test pattern that varies in both directions and to switch its
//! on-screen text off (`scenario-v4l2-hwcrop.sh`); the guest has no v4l2-ctl.

use std::process::ExitCode;

use anyhow::{Context as _, bail};
use v4l::control::{Control, MenuItem, Type, Value};

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("fovea-v4l2-ctl: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run() -> anyhow::Result<()> {
    let mut args = std::env::args().skip(1);
    let Some(path) = args.next() else {
        bail!("usage: fovea-v4l2-ctl DEVICE [NAME=VALUE]...");
    };
    let dev = v4l::Device::with_path(&path).with_context(|| format!("opening {path}"))?;
    let controls = dev.query_controls().context("VIDIOC_QUERYCTRL")?;
    let settings: Vec<String> = args.collect();
    if settings.is_empty() {
        for c in &controls {
            let value = match dev.control(c.id) {
                Ok(Control { value: Value::Integer(v), .. }) => v.to_string(),
                Ok(Control { value: Value::Boolean(b), .. }) => b.to_string(),
                Ok(other) => format!("{:?}", other.value),
                Err(_) => "-".into(),
            };
            println!("{} = {value}", c.name);
            for (i, item) in c.items.iter().flatten() {
                println!("    {i}: {item}");
            }
        }
        return Ok(());
    }
    for setting in &settings {
        let (name, value) =
            setting.split_once('=').with_context(|| format!("{setting:?} is not NAME=VALUE"))?;
        let c = controls
            .iter()
            .find(|c| c.name.eq_ignore_ascii_case(name))
            .with_context(|| format!("{path} has no control named {name:?}"))?;
        let v = match c.typ {
            Type::Menu | Type::IntegerMenu => {
                let items = c.items.as_deref().unwrap_or_default();
                let by_name = items.iter().find(|(_, item)| match item {
                    MenuItem::Name(n) => n.eq_ignore_ascii_case(value),
                    MenuItem::Value(v) => v.to_string() == value,
                });
                match (by_name, value.parse::<u32>()) {
                    (Some((i, _)), _) => Value::Integer(i64::from(*i)),
                    (None, Ok(i)) if items.iter().any(|(j, _)| *j == i) => {
                        Value::Integer(i64::from(i))
                    }
                    _ => bail!(
                        "{name}: no item {value:?} (items: {})",
                        items
                            .iter()
                            .map(|(i, m)| format!("{i} {m}"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                }
            }
            Type::Boolean => Value::Boolean(matches!(value, "1" | "true" | "on")),
            _ => Value::Integer(value.parse().with_context(|| format!("{name}: {value:?}"))?),
        };
        dev.set_control(Control { id: c.id, value: v })
            .with_context(|| format!("VIDIOC_S_CTRL {name} = {value}"))?;
        println!("fovea-v4l2-ctl: {path}: {} = {value}", c.name);
    }
    Ok(())
}
