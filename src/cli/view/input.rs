//! The viewer's keys and mouse: playback, stepping and scrubbing, amplification, the
//! switches, the method and the orbit camera (`KEYS`).

use super::{App, KEYS};
use winit::event::{ElementState, MouseButton};
use winit::event_loop::ActiveEventLoop;
use winit::keyboard::{Key, NamedKey};

impl App {
    /// Frames the scene plays (the take's before the window opens).
    fn frames(&self) -> usize {
        self.state
            .as_ref()
            .map_or(self.take.frames(), |w| w.scene.batch.frames())
    }

    pub(super) fn key(&mut self, key: &Key, event_loop: &ActiveEventLoop) {
        let rate = self.take.rate_hz;
        match key {
            Key::Named(NamedKey::Space) => self.playing = !self.playing,
            Key::Named(NamedKey::ArrowRight) => {
                self.playing = false;
                self.frame = self.frame.floor() + 1.0;
            }
            Key::Named(NamedKey::ArrowLeft) => {
                self.playing = false;
                self.frame = (self.frame.floor() - 1.0).max(0.0);
            }
            Key::Named(NamedKey::PageUp) => self.frame = (self.frame - rate).max(0.0),
            Key::Named(NamedKey::PageDown) => self.frame += rate,
            Key::Named(NamedKey::Home) => self.frame = 0.0,
            Key::Named(NamedKey::End) => self.frame = self.frames().saturating_sub(1) as f64,
            Key::Named(NamedKey::ArrowUp) => self.amplify = (self.amplify + 0.1).min(5.0),
            Key::Named(NamedKey::ArrowDown) => self.amplify = (self.amplify - 0.1).max(0.0),
            Key::Named(NamedKey::Escape) => event_loop.exit(),
            Key::Character(c) => match c.as_str() {
                "q" => event_loop.exit(),
                "h" => self.head_motion = !self.head_motion,
                "w" => self.wrinkles = !self.wrinkles,
                "r" => {
                    if let Some(w) = self.state.as_mut() {
                        w.orbit = (0.0, 0.0);
                    }
                }
                "?" => eprintln!("keys: {KEYS}"),
                "m" => self.rebind_next(),
                d if d.len() == 1 && d.as_bytes()[0].is_ascii_digit() => {
                    let tenth = f64::from(d.as_bytes()[0] - b'0');
                    self.frame = (tenth / 10.0 * self.frames() as f64).floor();
                }
                _ => {}
            },
            _ => {}
        }
    }

    /// The left button orbits the camera as it drags; the right one scrubs.
    pub(super) fn button(&mut self, button: MouseButton, state: ElementState) {
        let pressed = state == ElementState::Pressed;
        match button {
            MouseButton::Left => self.drag = pressed.then_some(self.cursor),
            MouseButton::Right => {
                self.scrubbing = pressed;
                if pressed {
                    self.playing = false;
                    self.scrub_to(self.cursor.0);
                }
            }
            _ => {}
        }
    }

    /// The cursor at (x, y) pixels: orbit while the left button drags, scrub while the right.
    pub(super) fn moved_to(&mut self, x: f64, y: f64) {
        self.cursor = (x, y);
        if self.scrubbing {
            self.scrub_to(x);
        }
        if let (Some((x0, y0)), Some(w)) = (self.drag, self.state.as_mut()) {
            w.orbit.0 -= ((x - x0) * 0.01) as f32;
            w.orbit.1 = (w.orbit.1 - ((y - y0) * 0.01) as f32).clamp(-1.4, 1.4);
            self.drag = Some((x, y));
        }
    }

    /// The frame as far through the take as `x` is across the window.
    fn scrub_to(&mut self, x: f64) {
        let Some(w) = &self.state else { return };
        self.frame = frame_across(x, w.config.width, self.frames());
    }
}

/// The frame of `frames` as far through them as pixel `x` is across a window `width` wide
/// (the first at the left edge or beyond, the last at the right edge or beyond).
fn frame_across(x: f64, width: u32, frames: usize) -> f64 {
    let across = (x / f64::from(width.max(1))).clamp(0.0, 1.0);
    (across * frames.saturating_sub(1) as f64).round()
}

#[cfg(test)]
mod tests {
    use super::frame_across;

    #[test]
    fn scrubbing_maps_the_window_across_onto_the_take() {
        assert_eq!(frame_across(0.0, 1280, 1500), 0.0);
        assert_eq!(frame_across(-40.0, 1280, 1500), 0.0);
        assert_eq!(frame_across(640.0, 1280, 1500), 750.0);
        assert_eq!(frame_across(1280.0, 1280, 1500), 1499.0);
        assert_eq!(frame_across(5000.0, 1280, 1500), 1499.0);
        assert_eq!(frame_across(10.0, 0, 1), 0.0);
    }
}
