#!/usr/bin/env python3
"""Write headset-lesson.json: the phantom lesson (assets/lessons/phantom-thorax.toml) taken in a
headset with two controllers at 90 Hz. The panel is on the left controller (turned so that it
faces the user); the right controller's ray presses its buttons (next, an option) and picks in
the volume: the tumour for the point question, its two sides with the ruler for the measure
question, and its tip marks a biopsy path's entry and target. The scene is at its default
placement (LPS mm to world metres: x, z, -y over 1000); picks stay inside a crop box around the
tumour, as a lesson step that crops to it shows. Run from this folder; the output is
deterministic. `medxr lesson run phantom-thorax --headless --recording headset-lesson.json`
replays it with the grades."""

import json
import math

RATE_HZ = 90.0
HEAD = {"position": [0.0, 0.35, 0.7], "rotation": [0.0, 0.0, 0.0, 1.0]}
IDENTITY = [0.0, 0.0, 0.0, 1.0]
# The panel's place on the left grip and its size (plugins/gestures/src/panel.rs).
PANEL_OFFSET = [0.0, 0.12, -0.04]
PANEL_TILT_DEG = -30.0
PANEL_SIZE = [0.32, 0.20]
# The lesson page's buttons (centres, panel fractions from the top-left corner;
# plugins/lessons/src/headset.rs): next, and the second of two options.
NEXT = [0.835, 0.915]
SECOND_OF_TWO = [0.5, 0.5 + 0.10 + 0.015 + 0.05]


def quat_axis_angle(axis, degrees):
    n = math.sqrt(sum(c * c for c in axis))
    s = math.sin(math.radians(degrees) / 2.0)
    return [c / n * s for c in axis] + [math.cos(math.radians(degrees) / 2.0)]


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def rotate(q, v):
    p = quat_mul(quat_mul(q, list(v) + [0.0]), [-q[0], -q[1], -q[2], q[3]])
    return p[:3]


def world(lps):
    x, y, z = lps
    return [x / 1000.0, z / 1000.0, -y / 1000.0]


# The left grip turned up by the panel's tilt, so the panel itself faces +z (the user).
GRIP_ROTATION = quat_axis_angle([1.0, 0.0, 0.0], -PANEL_TILT_DEG)
GRIP = {"position": [-0.25, 1.0, 0.3], "rotation": GRIP_ROTATION}
PANEL_CENTRE = [g + o for g, o in zip(GRIP["position"], rotate(GRIP_ROTATION, PANEL_OFFSET))]
LEFT = {"Controller": {"aim": GRIP, "grip": GRIP, "trigger": 0.0, "squeeze": 0.0,
                       "thumbstick": [0.0, 0.0]}}
# Controller rotations whose ray (-z of the aim) runs along LPS +y, +x and -x.
ALONG_POSTERIOR = IDENTITY
ALONG_LEFT = quat_axis_angle([0.0, 1.0, 0.0], -90.0)
ALONG_RIGHT = quat_axis_angle([0.0, 1.0, 0.0], 90.0)


def right(position, rotation=IDENTITY, trigger=0.0):
    pose = {"position": position, "rotation": list(rotation)}
    return {"Controller": {"aim": pose, "grip": pose, "trigger": trigger, "squeeze": 0.0,
                           "thumbstick": [0.0, 0.0]}}


class Frames:
    def __init__(self):
        self.frames = []

    def hold(self, seconds, position, rotation=IDENTITY, trigger=0.0):
        for _ in range(round(seconds * RATE_HZ)):
            self.frames.append({"time": round(len(self.frames) / RATE_HZ, 6), "head": HEAD,
                                "left": LEFT, "right": right(position, rotation, trigger)})

    def press(self, position, rotation=IDENTITY):
        """Point, pull the trigger, let go."""
        self.hold(0.15, position, rotation)
        self.hold(0.15, position, rotation, trigger=1.0)
        self.hold(0.15, position, rotation)

    def panel(self, uv):
        """Press the panel at uv from 25 cm in front of it."""
        x = (uv[0] - 0.5) * PANEL_SIZE[0]
        y = (0.5 - uv[1]) * PANEL_SIZE[1]
        self.press([PANEL_CENTRE[0] + x, PANEL_CENTRE[1] + y, PANEL_CENTRE[2] + 0.25])


def main():
    f = Frames()
    f.panel(NEXT)                      # 1 -> 2: the lungs
    f.panel(SECOND_OF_TWO)             # "the left lung"
    f.panel(NEXT)                      # 2 -> 3: the airway
    f.panel(NEXT)                      # 3 -> 4: the spine
    f.panel(NEXT)                      # 4 -> 5: the tumour (pick tool)
    # From in front of the chest at the tumour's centre (-80, 0, 40), straight back.
    f.press(world([-80.0, -250.0, 40.0]), ALONG_POSTERIOR)
    f.panel(NEXT)                      # 5 -> 6: its size (ruler)
    # Its two sides: from the patient's right, then from the left, through its centre.
    f.press(world([-250.0, 0.0, 40.0]), ALONG_LEFT)
    f.press(world([250.0, 0.0, 40.0]), ALONG_RIGHT)
    f.panel(NEXT)                      # 6 -> 7: the biopsy path (path tool, at the tip)
    f.press(world([-80.0, -97.0, 45.0]))
    f.press(world([-80.0, 0.0, 40.0]))
    recording = {
        "format": 1,
        "description": "The phantom lesson in a headset: next and an option pressed on the "
                       "panel, the tumour picked, measured with the ruler and a biopsy path "
                       "planned by the controller's tip.",
        "tool": "pick",
        # Picks stop at soft tissue: inside the tumour's boundary voxels, not at the lung's edge.
        "iso": 0.0,
        # Around the tumour: picks start inside the lung.
        "crop": [[-95.0, -40.0, 25.0], [-65.0, 40.0, 55.0]],
        "placement": {"position": [0.0, 0.0, 0.0], "rotation": IDENTITY, "scale": 1.0},
        "panel": True,
        "frames": f.frames,
    }
    with open("headset-lesson.json", "w") as out:
        json.dump(recording, out, separators=(",", ":"))
        out.write("\n")


if __name__ == "__main__":
    main()
