//! XR and gesture tools as plain data: device frames (head, controllers, hand joints, mouse) turn
//! into one stream of tool inputs per hand, gestures are recognised with hysteresis, and tools act
//! on a placed scene object (the volume and its meshes), emitting events with their results.
//! Recordings of device frames replay through the same path, headless, in tests and in the app.

pub mod bindings;
pub mod gesture;
pub mod input;
pub mod panel;
pub mod record;
pub mod tools;
