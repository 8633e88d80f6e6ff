"""Draw docs/deploy/wiring.png: the companion computer, flight controller, arm board, servo bus and
EPM, with their data links and power (thesis 2.5: battery to the board's 12 V step-down, the
drone's 5 V to its 3.3 V regulator, the EPM's PWM level-shifted to 5 V).

Run: ``python docs/tools/draw_wiring.py`` (writes the PNG next to the deployment files).
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
from matplotlib.patches import FancyBboxPatch

OUT = Path(__file__).resolve().parent.parent / "deploy" / "wiring.png"
COLOURS = {
    "battery": "#c0392b",
    "12 V": "#e67e22",
    "5 V": "#d4ac0d",
    "data": "#2471a3",
    "PWM": "#239b56",
}
Box = tuple[float, float, float, float]  # x, y, width, height


def box(ax: plt.Axes, where: Box, title: str, lines: list[str], face: str = "#f4f6f7") -> None:
    x, y, w, h = where
    style = "round,pad=0.02,rounding_size=0.08"
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle=style, fc=face, ec="#34495e", lw=1.5))
    ax.text(x + w / 2, y + h - 0.18, title, ha="center", va="top", fontsize=11, weight="bold")
    for i, line in enumerate(lines):
        ax.text(x + w / 2, y + h - 0.55 - 0.3 * i, line, ha="center", va="top", fontsize=8.5)


def wire(
    ax: plt.Axes,
    points: list[tuple[float, float]],
    kind: str,
    label: str,
    at: int = 0,
    offset: tuple[float, float] = (0.0, 0.12),
    arrow: bool = True,
) -> None:
    colour = COLOURS[kind]
    xs, ys = zip(*points, strict=True)
    ax.plot(xs[:-1], ys[:-1], color=colour, lw=2.2, solid_capstyle="round")
    ax.annotate(
        "",
        xy=points[-1],
        xytext=points[-2],
        arrowprops={
            "arrowstyle": "-|>" if arrow else "-",
            "color": colour,
            "lw": 2.2,
            "shrinkA": 0,
            "shrinkB": 0,
        },
    )
    (x0, y0), (x1, y1) = points[at], points[at + 1]
    ax.text(
        (x0 + x1) / 2 + offset[0],
        (y0 + y1) / 2 + offset[1],
        label,
        color=colour,
        fontsize=8.5,
        ha="center",
        va="bottom",
        weight="bold",
        bbox={"fc": "white", "ec": "none", "pad": 1.0, "alpha": 0.85},
    )


def draw(out: Path = OUT) -> Path:
    fig, ax = plt.subplots(figsize=(15, 9.5))
    ax.set_xlim(0, 15)
    ax.set_ylim(0, 9.5)
    ax.axis("off")

    battery = ["4S-6S LiPo", "(the board's step-down", "takes up to 36 V)"]
    box(ax, (0.3, 7.2, 3.2, 1.8), "Battery", battery, "#fdedec")
    box(ax, (4.6, 7.2, 2.8, 1.8), "Power module", ["to the flight controller"], "#fdedec")
    box(
        ax,
        (8.3, 7.2, 2.9, 1.8),
        "5 V BEC",
        ["5 V, 3 A or more", "the Pi, the board (logic, EPM)"],
        "#fef9e7",
    )
    box(
        ax,
        (0.3, 3.7, 3.6, 2.6),
        "Flight controller",
        [
            "ArduPilot or PX4",
            "TELEM2: MAVLink 2",
            "921600 8N1, 3.3 V",
            "(TX, RX, GND; not its 5 V)",
        ],
    )
    box(
        ax,
        (5.0, 3.7, 3.8, 2.6),
        "Companion (Raspberry Pi)",
        [
            "payload-ctrl run (systemd)",
            "UART GPIO14 TX / GPIO15 RX",
            "= /dev/ttyAMA0",
            "USB: the board's USB-UART",
        ],
    )
    box(
        ax,
        (10.0, 3.7, 4.6, 2.6),
        "Arm board (STM32F042K6)",
        [
            "UART from the companion 115200 8N1",
            "12 V step-down LMZM33606 (6 A)",
            "3.3 V LDO from the drone's 5 V",
            "half-duplex servo UART; EPM PWM",
        ],
    )
    box(ax, (0.3, 0.4, 8.9, 2.3), "Servo bus: three Dynamixel AX-12A, daisy-chained", [])
    servos = (("ID 1", "J1 base"), ("ID 2", "J2 shoulder"), ("ID 3", "J3 elbow"))
    for i, (name, role) in enumerate(servos):
        x = 0.8 + 2.9 * i
        box(ax, (x, 0.6, 2.2, 1.4), f"AX-12A {name}", [role, "12 V, GND, DATA"], "#eaf2f8")
        if i:
            wire(ax, [(x - 0.7, 1.3), (x, 1.3)], "12 V", "3-pin", offset=(0.0, 0.1), arrow=False)
    box(
        ax,
        (10.0, 0.4, 4.6, 2.3),
        "OpenGrab EPM v3",
        [
            "PWM 50 Hz, level-shifted to 5 V",
            "> 1.75 ms on (2125 us)",
            "< 1.25 ms off (870 us)",
            "holds without power",
        ],
        "#e9f7ef",
    )

    # power
    wire(ax, [(3.5, 8.1), (4.6, 8.1)], "battery", "battery")
    wire(ax, [(6.0, 7.2), (6.0, 6.75), (2.1, 6.75), (2.1, 6.3)], "battery", "power + current", at=1)
    wire(
        ax,
        [(1.9, 9.0), (1.9, 9.3), (14.3, 9.3), (14.3, 6.3)],
        "battery",
        "battery to the board's 12 V step-down",
        at=1,
    )
    wire(ax, [(9.75, 9.3), (9.75, 9.0)], "battery", "")
    wire(ax, [(8.7, 7.2), (8.7, 6.3)], "5 V", "5 V", offset=(-0.3, 0.0))
    wire(ax, [(10.9, 7.2), (10.9, 6.3)], "5 V", "5 V (logic, EPM)", offset=(0.75, 0.0))
    wire(
        ax, [(10.6, 3.7), (10.6, 3.3), (7.4, 3.3), (7.4, 2.7)], "12 V", "12 V (1.5 A a servo)", at=1
    )

    # data
    wire(ax, [(5.0, 5.3), (3.9, 5.3)], "data", "MAVLink 2", offset=(0.0, 0.08))
    wire(ax, [(3.9, 4.7), (5.0, 4.7)], "data", "", offset=(0.0, -0.38))
    wire(ax, [(8.8, 5.0), (10.0, 5.0)], "data", "BaCa frames", offset=(0.0, 0.08))
    wire(ax, [(10.0, 4.4), (8.8, 4.4)], "data", "", offset=(0.0, -0.38))
    wire(
        ax,
        [(11.6, 3.7), (11.6, 3.0), (8.4, 3.0), (8.4, 2.7)],
        "data",
        "servo DATA, half duplex",
        at=1,
        offset=(0.9, 0.02),
    )
    wire(ax, [(13.0, 3.7), (13.0, 2.7)], "PWM", "EPM cable: 5 V, GND, PWM", offset=(0.0, 0.0))

    for i, (kind, colour) in enumerate(COLOURS.items()):
        ax.plot([11.7, 12.2], [8.75 - 0.32 * i] * 2, color=colour, lw=3)
        ax.text(12.35, 8.75 - 0.32 * i, kind, va="center", fontsize=9)
    ax.text(
        7.5,
        0.05,
        "All grounds common. Props off on the bench."
        " The board's USB-UART and the Pi's UART are 3.3 V logic.",
        ha="center",
        fontsize=9,
        style="italic",
    )
    fig.suptitle("payload-ctrl: wiring and power", fontsize=14, weight="bold", y=0.99)
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


if __name__ == "__main__":
    print(draw())
