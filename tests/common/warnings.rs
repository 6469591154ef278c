//! Counting the warnings a test's app logs: install [`CaptureWarnings`]
//! once per test binary (a global subscriber), then [`run`] frames.

use bevy::log::tracing::{self, Level, Subscriber, field::Visit};
use bevy::log::tracing_subscriber::{Layer, layer::Context};
use bevy::prelude::*;
use std::sync::Mutex;

use super::assert_all_transforms_finite;

static WARNINGS: Mutex<Vec<String>> = Mutex::new(Vec::new());

pub struct CaptureWarnings;

struct MessageVisitor<'a>(&'a mut String);

impl Visit for MessageVisitor<'_> {
    fn record_debug(&mut self, field: &tracing::field::Field, value: &dyn std::fmt::Debug) {
        if field.name() == "message" {
            self.0.push_str(&format!("{value:?}"));
        }
    }
}

impl<S: Subscriber> Layer<S> for CaptureWarnings {
    fn on_event(&self, event: &tracing::Event<'_>, _: Context<'_, S>) {
        if *event.metadata().level() == Level::WARN {
            let mut message = String::new();
            event.record(&mut MessageVisitor(&mut message));
            WARNINGS.lock().unwrap().push(message);
        }
    }
}

pub fn take_warnings() -> Vec<String> {
    std::mem::take(&mut *WARNINGS.lock().unwrap())
}

/// Runs `frames` frames, checking every `Transform` stays finite; returns
/// the bevy_ik_rig warnings logged meanwhile.
pub fn run(name: &str, app: &mut App, frames: usize) -> Vec<String> {
    for _ in 0..frames {
        app.update();
        assert_all_transforms_finite(app);
    }
    let warnings: Vec<String> = take_warnings()
        .into_iter()
        .filter(|w| w.contains("bevy_ik_rig"))
        .collect();
    println!("{name}: {warnings:?}");
    warnings
}
