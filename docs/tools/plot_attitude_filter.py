"""Draw docs/img/attitude-filter.png: raw roll with vibration, filtered roll, true roll.

Seeded (the same picture every run): ``.venv/bin/python docs/tools/plot_attitude_filter.py``.
Prints the error figures quoted in docs/attitude-filter.md.
"""

from __future__ import annotations

import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from payload_ctrl.app.wiring import controller_settings
from payload_ctrl.config import default_config
from payload_ctrl.estimation.angles import wrap_angle
from payload_ctrl.estimation.attitude import AttitudeFilter
from payload_ctrl.estimation.synthetic import Fault, attitude_stream

SEED = 7
DURATION_S = 8.0
OUT = Path(__file__).resolve().parent.parent / "img" / "attitude-filter.png"


def rms(values: list[float]) -> float:
    return math.sqrt(sum(v * v for v in values) / len(values))


def with_gaps(t: list[float], *series: list[float]) -> tuple[list[float], ...]:
    """Insert NaN where samples are missing for more than 50 ms, so lines break at dropouts."""
    out: tuple[list[float], ...] = tuple([] for _ in range(len(series) + 1))
    for k, tk in enumerate(t):
        if k and tk - t[k - 1] > 0.05:
            for column in out:
                column.append(math.nan)
        out[0].append(tk)
        for column, values in zip(out[1:], series, strict=True):
            column.append(values[k])
    return out


def main() -> None:
    stream = attitude_stream(DURATION_S, seed=SEED)
    f = AttitudeFilter(controller_settings(default_config()).attitude_filter)
    t_out: list[float] = []
    t: list[float] = []
    raw: list[float] = []
    est: list[float] = []
    true: list[float] = []
    raw_err: list[float] = []
    est_err: list[float] = []
    for s in stream:
        verdict = f.update(s.sample)
        if s.fault is Fault.OUTLIER:
            if abs(s.sample.roll - s.true_angles[0]) > 0.2:  # this spike is on the roll
                t_out.append(s.sample.time_boot_s)
            continue
        if not verdict.accepted:
            continue
        estimate = f.latest()
        assert estimate is not None
        t.append(s.sample.time_boot_s)
        raw.append(math.degrees(s.sample.roll))
        est.append(math.degrees(estimate.roll))
        true.append(math.degrees(s.true_angles[0]))
        raw_err.append(math.degrees(wrap_angle(s.sample.roll - s.true_angles[0])))
        est_err.append(math.degrees(wrap_angle(estimate.roll - s.true_angles[0])))
    t_p, raw_p, est_p, true_p, raw_err_p, est_err_p = with_gaps(t, raw, est, true, raw_err, est_err)

    fig, (top, bottom) = plt.subplots(
        2, 1, figsize=(10, 6.5), sharex=True, gridspec_kw={"height_ratios": [3, 1.4]}
    )
    sent = "ATTITUDE roll as sent (noise + 37 Hz vibration)"
    top.plot(t_p, raw_p, color="0.65", lw=0.8, label=sent)
    top.plot(t_p, true_p, color="k", lw=1.2, ls="--", label="true roll")
    top.plot(t_p, est_p, color="tab:blue", lw=1.4, label="filtered roll")
    top.plot(
        t_out,
        [13.0] * len(t_out),
        "v",
        color="tab:red",
        ms=6,
        label="roll outliers of +-29 deg (off scale): gated, counted",
    )
    top.set_ylabel("roll (deg)")
    top.set_ylim(-13, 20)
    top.legend(loc="upper center", ncol=2, fontsize=8)
    top.set_title(f"Attitude filter, seeded synthetic stream (seed {SEED}): 10 deg sway at 0.5 Hz")
    top.grid(alpha=0.3)
    bottom.plot(t_p, raw_err_p, color="0.65", lw=0.8, label="raw error")
    bottom.plot(t_p, est_err_p, color="tab:blue", lw=1.2, label="filtered error")
    bottom.set_ylabel("error (deg)")
    bottom.set_xlabel("vehicle time (s); gaps: dropouts of 0.25 s and of 0.8 s (restart)")
    bottom.set_ylim(-2.5, 3.5)
    bottom.legend(loc="upper center", ncol=2, fontsize=8)
    bottom.grid(alpha=0.3)
    fig.tight_layout()
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=110, metadata={"Software": None})
    c = f.counters()
    print(f"wrote {OUT}")
    print(f"roll RMS error: raw {rms(raw_err):.3f} deg, filtered {rms(est_err):.3f} deg")
    print(
        f"roll max error: raw {max(map(abs, raw_err)):.2f}, filtered {max(map(abs, est_err)):.2f}"
    )
    print(
        f"samples {len(stream)}: accepted {c.accepted}, outlier {c.outlier}, "
        f"duplicate {c.duplicate}, out of order {c.out_of_order}, restarts {c.reset_time_gap}"
    )


if __name__ == "__main__":
    main()
