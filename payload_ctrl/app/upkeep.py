"""The process's upkeep beside the traffic: the signing timestamp kept on disk, the recording's
health, wall clock steps, and the logs of drops, states and what could not be saved."""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from pathlib import Path

from payload_ctrl.app.logs import GrowthThrottle
from payload_ctrl.app.ports import BoardPort
from payload_ctrl.app.recording import Recorder
from payload_ctrl.core.events import ArmState, MagnetState, Severity, StatusText
from payload_ctrl.mavlink.drop_report import MavlinkDrops
from payload_ctrl.mavlink.signing import store_timestamp

log = logging.getLogger("payload_ctrl")

SIGNING_PERSIST_PERIOD_S = 10.0
DROP_LOG_PERIOD_S = 5.0
"""Board-link and MAVLink drops are logged when they grow, at most this often (s), and once more
at exit."""
WALL_STEP_S = 1.0
"""A change of the wall clock against the monotonic one of more than this (s) is a step (NTP, a
GPS fix, ``date``): logged and marked in the recording (both clocks slew alike, so nothing else
moves them apart)."""


class Upkeep:
    """Timers and logs of the process's own health; each says what it found, none raises.

    Parameters
    ----------
    clock, wall:
        The loop's monotonic time and the wall time (s), read together for wall clock steps.
    wall_skew_s:
        The wall clock's offset from ``clock`` at the start (s).
    key_path:
        The signing key file (None: not signing, no timestamp to keep).
    signing_timestamp:
        The codec's signing timestamp now (10 us units since 2015, as stored).
    recorder, board, mavlink_drops:
        The recording (or None), the board link and the MAVLink drop counters watched.
    say:
        Sends a STATUSTEXT at ``now`` (what cannot be saved is said to the ground too).
    """

    def __init__(
        self,
        clock: Callable[[], float],
        wall: Callable[[], float],
        wall_skew_s: float,
        *,
        key_path: Path | None,
        signing_timestamp: Callable[[], int],
        recorder: Recorder | None,
        board: BoardPort,
        mavlink_drops: MavlinkDrops,
        say: Callable[[float, StatusText], None],
    ) -> None:
        self._clock = clock
        self._wall = wall
        self._wall_skew_s = wall_skew_s
        """The wall clock's offset from the loop's clock (s), as last seen."""
        self.key_path = key_path
        self._signing_timestamp = signing_timestamp
        self._recorder = recorder
        self._board = board
        self._mavlink_drops = mavlink_drops
        self._say = say
        self._next_signing_persist_s = -math.inf
        self._last_states: tuple[ArmState, MagnetState] | None = None
        self._board_drops_log = GrowthThrottle(DROP_LOG_PERIOD_S)
        self._mavlink_drops_log = GrowthThrottle(DROP_LOG_PERIOD_S)
        self._mavlink_refusals_logged = mavlink_drops.refusals()
        self.save_failures = 0
        """Signing timestamps that could not be written (the recording counts its own)."""
        self._not_saving: dict[str, str] = {}
        """What cannot be saved now -> why (said once when it starts, logged when it ends)."""
        self._recording_losses = 0
        self._last_recording_loss_s = -math.inf

    def signing_due(self, now: float) -> bool:
        """Whether the signing timestamp is to be stored at ``now`` (then the next is timed)."""
        if self.key_path is None or now < self._next_signing_persist_s:
            return False
        self._next_signing_persist_s = now + SIGNING_PERSIST_PERIOD_S
        return True

    def store_signing_timestamp(self, now: float, _item: None) -> None:
        """Persist the signing timestamp; a disk that refuses is said, counted, and survived."""
        assert self.key_path is not None
        try:
            store_timestamp(self.key_path, self._signing_timestamp())
        except OSError as err:
            self.save_failures += 1
            self._not_saved(now, "signing timestamp", err.strerror or str(err))
        else:
            self._saved_again("signing timestamp")

    def check_recording(self, now: float, _item: None) -> None:
        """Flush the recording when due (a quiet link writes nothing that would); say when it
        starts failing (disk full, read-only) and when it recovers."""
        recorder = self._recorder
        if recorder is None:
            return
        recorder.flush_if_due()
        if recorder.lost_writes != self._recording_losses:
            self._recording_losses = recorder.lost_writes
            self._last_recording_loss_s = now
            self._not_saved(now, "recording", recorder.error)
        elif now - self._last_recording_loss_s > DROP_LOG_PERIOD_S:
            self._saved_again("recording")  # flushed for a while without a failure

    def check_wall_clock(self, now: float) -> None:
        """Say (and mark in the recording) that the wall clock stepped; nothing else follows it
        (the two clocks read together: the pass's own time would count its work as a step)."""
        skew = self._wall() - self._clock()
        step = skew - self._wall_skew_s
        if abs(step) <= WALL_STEP_S:
            return
        self._wall_skew_s = skew
        log.warning(
            "the wall clock stepped %+.3f s; the loop and the recording's times keep the"
            " monotonic clock",
            step,
        )
        if self._recorder is not None:
            self._recorder.mark_wall_step(now, step)

    def _not_saved(self, now: float, what: str, reason: str) -> None:
        """Say once, in the log and by STATUSTEXT, that ``what`` cannot be saved and why."""
        if self._not_saving.get(what) == reason:
            return
        self._not_saving[what] = reason
        log.error("%s not saved: %s (the controller goes on)", what, reason)
        self._say(now, StatusText(Severity.ERROR, f"{what} not saved: {reason}"))

    def _saved_again(self, what: str) -> None:
        if self._not_saving.pop(what, None) is not None:
            log.warning("%s saved again", what)

    def log_board_drops(self, now: float) -> None:
        """Say what the board link's decoder dropped, when it grew (at most every period)."""
        d = self._board.drops
        if not self._board_drops_log.due(now, (d.dropped, d.garbage_bytes)):
            return
        log.warning(
            "board link dropped %d frames (%d bad checksum, %d unknown id, %d bad length, "
            "%d bad value) and %d garbage bytes",
            d.dropped,
            d.bad_checksum,
            d.unknown_id,
            d.bad_length,
            d.bad_value,
            d.garbage_bytes,
        )

    def log_mavlink_drops(self, now: float) -> None:
        """Say what the MAVLink side dropped or left alone, when it grew (at most every period):
        a warning when a refusal or a loss grew, else information."""
        drops = self._mavlink_drops
        refusals = drops.refusals()
        if not self._mavlink_drops_log.due(now, (*refusals, *drops.others())):
            return
        grew = refusals != self._mavlink_refusals_logged
        self._mavlink_refusals_logged = refusals
        log.log(logging.WARNING if grew else logging.INFO, "%s", drops.line())

    def log_state_changes(self, states: tuple[ArmState, MagnetState]) -> None:
        """Log the arm's and the magnet's states when either changed."""
        if states != self._last_states:
            self._last_states = states
            log.info("arm %s, magnet %s", states[0].name, states[1].name)

    def log_final_counts(self, unrecorded_bytes: int) -> None:
        """At exit: the drops not yet logged, and the board link's counts."""
        self.log_board_drops(math.inf)
        self.log_mavlink_drops(math.inf)
        c = self._board.counters
        log.info(
            "board link: %d statuses, %d commands sent, %d not sent (port closed), %d pings, "
            "%d opens, %d timeouts, %d board resets; %d MAVLink bytes not recorded",
            c.statuses,
            c.commands_sent,
            c.not_sent,
            c.pings_sent,
            c.opens,
            c.timeouts,
            c.board_resets,
            unrecorded_bytes,
        )

    def log_losses(self) -> None:
        """At exit, after the recording closed: what was not saved, if anything."""
        recorder = self._recorder
        if recorder is not None and (recorder.lost_writes or self.save_failures):
            log.warning(
                "not saved: %d recording writes (%s), %d signing timestamps",
                recorder.lost_writes,
                recorder.error or "-",
                self.save_failures,
            )
