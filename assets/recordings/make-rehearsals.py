#!/usr/bin/env python3
"""Write the four rehearsal recordings of the embedded phantom: a biopsy path, a burr resection
of the tumour, a blade's cut through it and a screw placed in a vertebra. Each is a right controller moving at 90 Hz, as a
headset samples it, with the scene at its default placement (LPS mm to world metres:
x, z, -y over 1000). Run from this folder; the recordings are deterministic."""

import json
import math

RATE_HZ = 90.0
HEAD = {"position": [0.0, 0.35, 0.7], "rotation": [0.0, 0.0, 0.0, 1.0]}
IDENTITY = [0.0, 0.0, 0.0, 1.0]


def world(lps):
    x, y, z = lps
    return [x / 1000.0, z / 1000.0, -y / 1000.0]


def lerp(a, b, t):
    return [p + (q - p) * t for p, q in zip(a, b)]


def controller(at_lps, rotation=IDENTITY, trigger=0.0, squeeze=0.0):
    pose = {"position": world(at_lps), "rotation": list(rotation)}
    return {"Controller": {"aim": pose, "grip": pose, "trigger": trigger,
                           "squeeze": squeeze, "thumbstick": [0.0, 0.0]}}


class Frames:
    def __init__(self):
        self.frames = []

    def add(self, right):
        self.frames.append({"time": round(len(self.frames) / RATE_HZ, 6), "head": HEAD,
                            "left": "Absent", "right": right})

    def hold(self, seconds, **kw):
        for _ in range(round(seconds * RATE_HZ)):
            self.add(controller(**kw))

    def move(self, a, b, seconds, **kw):
        n = round(seconds * RATE_HZ)
        for i in range(n + 1):
            self.add(controller(lerp(a, b, i / n), **kw))


def recording(description, tool, rehearsal, frames):
    return {"format": 1, "description": description, "tool": tool, "iso": -500.0, "crop": None,
            "placement": {"position": [0.0, 0.0, 0.0], "rotation": IDENTITY, "scale": 1.0},
            "rehearsal": rehearsal, "frames": frames.frames}


def quat_mul(a, b):
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz]


def quat_axis_angle(axis, degrees):
    n = math.sqrt(sum(c * c for c in axis))
    s = math.sin(math.radians(degrees) / 2.0)
    return [c / n * s for c in axis] + [math.cos(math.radians(degrees) / 2.0)]


def quat_inverse(q):
    return [-q[0], -q[1], -q[2], q[3]]


def rotate(q, v):
    p = quat_mul(quat_mul(q, list(v) + [0.0]), quat_inverse(q))
    return p[:3]


def slerp(a, b, t):
    dot = sum(x * y for x, y in zip(a, b))
    if dot < 0.0:
        b, dot = [-c for c in b], -dot
    theta = math.acos(min(1.0, dot))
    if theta < 1e-9:
        return list(a)
    wa, wb = math.sin((1 - t) * theta) / math.sin(theta), math.sin(t * theta) / math.sin(theta)
    return [wa * x + wb * y for x, y in zip(a, b)]


def biopsy():
    # Entry on the anterior skin of the right chest (the torso's ellipse, 170 x 110 mm, at
    # x = -80 mm: y = -97.06 mm) in the space between the ribs at z = 30 and 60 mm, target the
    # tumour's centre: the controller's tip touches each and the trigger is pressed there.
    entry, target = [-80.0, -97.0, 45.0], [-80.0, 0.0, 40.0]
    f = Frames()
    f.hold(0.2, at_lps=entry)
    f.hold(0.2, at_lps=entry, trigger=1.0)
    f.hold(0.1, at_lps=entry)
    f.move(entry, target, 1.0)
    f.hold(0.2, at_lps=target, trigger=1.0)
    f.hold(0.1, at_lps=target)
    return recording(
        "Biopsy path for the phantom's tumour: entry on the anterior chest wall between the "
        "ribs at z = 30 and 60 mm, target the tumour's centre, an 18 G needle (1.2 mm) kept "
        "5 mm from the ribs.",
        "path", {"path_diameter_mm": 1.2, "margin_mm": 5.0}, f)


def resection():
    # Three passes of a 5 mm burr along x through the tumour (centre (-80, 0, 40), radius
    # 10 mm), 5 mm apart in z so that their capsules only touch, each inside the tumour.
    f = Frames()
    for dz, half in ((0.0, 6.0), (5.0, 4.0), (-5.0, 4.0)):
        a = [-80.0 - half, 0.0, 40.0 + dz]
        b = [-80.0 + half, 0.0, 40.0 + dz]
        f.hold(0.1, at_lps=a)
        f.move(a, b, 0.5, trigger=1.0)
        f.hold(0.1, at_lps=b)
    return recording(
        "Resection of the phantom's tumour with a 5 mm burr: three passes along x, 12, 8 and "
        "8 mm long, 5 mm apart, the lung protected.",
        "burr", {"burr_diameter_mm": 5.0, "protect": ["lung"]}, f)


def blade():
    # A 7.5 mm deep, 6.25 mm wide, 1 mm thick blade held level (it reaches along the
    # controller's aim, +y posterior; its edge runs along the controller's up, +z), drawn
    # 11.5 mm along x through the tumour: a 12.5 x 7.5 x 6.25 mm slab (0.586 ml), every corner
    # within the tumour. Its faces lie midway between the phantom's voxel samples (4 a voxel
    # edge), so that the sampled volume is the slab's own.
    a, b = [-86.6875, -4.0625, 40.0], [-75.1875, -4.0625, 40.0]
    f = Frames()
    f.hold(0.1, at_lps=a)
    f.move(a, b, 0.5, trigger=1.0)
    f.hold(0.1, at_lps=b)
    return recording(
        "A cut through the phantom's tumour with a 7.5 x 6.25 x 1 mm blade reaching posterior, "
        "drawn 11.5 mm along x, the lung protected.",
        "blade", {"blade_mm": [7.5, 6.25, 1.0], "protect": ["lung"]}, f)


def screw():
    # The 4.5 x 40 mm screw, lying beside the patient's left flank, grabbed at its centre and
    # carried to a vertebral body at z = 17.5 mm (mid-way between its end plates): tip 1 mm
    # behind the body's anterior surface (y = 50 mm), axis straight back along +y.
    half = (40.0 + 0.78 * 4.5) / 2.0
    final_rotation = quat_axis_angle([1.0, 0.0, 0.0], -90.0)  # model +z to LPS +y
    final_tip = [0.0, 51.0, 17.5]
    centre = [t + c for t, c in zip(final_tip, rotate(final_rotation, [0.0, 0.0, half]))]
    turn = quat_axis_angle([1.0, 1.0, 0.0], 35.0)  # the hand's turn on the way, in LPS
    start_rotation = quat_mul(quat_inverse(turn), final_rotation)
    start_centre = [220.0, 60.0, 20.0]
    start_tip = [c - r for c, r in zip(start_centre, rotate(start_rotation, [0.0, 0.0, half]))]
    # The same turn seen in the world: LPS axes sit in the world turned -90 degrees about x.
    axes = quat_axis_angle([1.0, 0.0, 0.0], -90.0)
    world_turn = quat_mul(quat_mul(axes, turn), quat_inverse(axes))
    f = Frames()
    f.hold(0.2, at_lps=start_centre)
    f.hold(0.1, at_lps=start_centre, squeeze=1.0)
    n = round(1.5 * RATE_HZ)
    for i in range(n + 1):
        t = i / n
        f.add(controller(lerp(start_centre, centre, t), slerp(IDENTITY, world_turn, t),
                         squeeze=1.0))
    f.hold(0.1, at_lps=centre, rotation=world_turn)
    return recording(
        "A 4.5 x 40 mm screw carried from beside the patient into a vertebral body: tip at "
        "(0, 51, 17.5) mm LPS, axis along +y (posterior), turned 35 degrees on the way.",
        "pick", {"implant": {"model": "../models/screw-4.5x40.stl", "rotation": start_rotation,
                             "translation": start_tip}}, f)


for name, make in (("biopsy-path", biopsy), ("burr-tumour", resection), ("blade-tumour", blade),
                   ("screw-vertebra", screw)):
    with open(f"{name}.json", "w") as out:
        json.dump(make(), out, indent=1)
        out.write("\n")
