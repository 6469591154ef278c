//! Counting the warnings a test's app logs: a test takes
//! [`capture_warnings`]'s guard first (it installs [`CaptureWarnings`], a
//! global subscriber, once per test binary), then [`run`]s frames.
//!
//! The subscriber sees every thread's events (Bevy's systems log from its
//! task pools' threads), so the tests of a binary that count warnings take
//! turns: while one holds the guard, no other's app runs, and it sees its
//! own warnings only.

use bevy::log::tracing::{self, Level, Subscriber, field::Visit};
use bevy::log::tracing_subscriber::{self, Layer, layer::Context, prelude::*};
use bevy::prelude::*;
use std::sync::{Mutex, MutexGuard, Once, PoisonError};

use super::assert_all_transforms_finite;

static WARNINGS: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// The INFO events' messages of bevy_ik_rig, beside the warnings.
static INFOS: Mutex<Vec<String>> = Mutex::new(Vec::new());

/// Held by the test that counts warnings (see [`capture_warnings`]).
static SERIAL: Mutex<()> = Mutex::new(());

/// The subscriber is installed once per process.
static INSTALL: Once = Once::new();

/// Records every WARN event's message; installed by [`capture_warnings`] only
/// (a global subscriber can be installed once per process).
struct CaptureWarnings;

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
        let level = *event.metadata().level();
        if level == Level::WARN || level == Level::INFO {
            let mut message = String::new();
            event.record(&mut MessageVisitor(&mut message));
            if level == Level::WARN {
                captured().push(message);
            } else if message.contains("bevy_ik_rig") {
                INFOS
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner)
                    .push(message);
            }
        }
    }
}

/// The captured warnings; a test that panicked holding the lock leaves
/// them usable.
fn captured() -> MutexGuard<'static, Vec<String>> {
    WARNINGS.lock().unwrap_or_else(PoisonError::into_inner)
}

/// Installs [`CaptureWarnings`] (the first time) and waits for the other
/// warning-counting tests of the binary to finish: hold the guard for the
/// whole test (take it first, so it is dropped after the test's apps).
/// The warnings captured so far are dropped; a test that failed holding
/// the guard does not stop the others.
#[must_use = "warnings are the test's own only while the guard is held"]
pub fn capture_warnings() -> MutexGuard<'static, ()> {
    INSTALL.call_once(|| tracing_subscriber::registry().with(CaptureWarnings).init());
    let guard = SERIAL.lock().unwrap_or_else(PoisonError::into_inner);
    take_warnings();
    take_infos();
    guard
}

pub fn take_warnings() -> Vec<String> {
    std::mem::take(&mut *captured())
}

/// The bevy_ik_rig INFO messages logged since the last call (or since the
/// guard was taken).
pub fn take_infos() -> Vec<String> {
    std::mem::take(&mut *INFOS.lock().unwrap_or_else(PoisonError::into_inner))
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
