"""Each command of a log gets its own answer (``review_commands.CommandLedger``): the ack of the
command it answers, whatever else is in flight, IN_PROGRESS first or not, re-sent or not."""

from __future__ import annotations

from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.review_commands import CommandLedger

SENDERS = ((255, 190), (1, 1), (1, 191))
RECEIVERS = ((1, 50), (1, 1))
COMMANDS = (211, 176, 47100, 512)
RESULTS = (0, 2, 4)  # ACCEPTED, DENIED, FAILED


def _long(target: tuple[int, int], command: int, confirmation: int = 0) -> object:
    return dialect.MAVLink_command_long_message(*target, command, confirmation, 1, 0, 0, 0, 0,
                                                0, 0)  # fmt: skip


def _ack(command: int, result: int, to: tuple[int, int], progress: int = 0) -> object:
    return dialect.MAVLink_command_ack_message(command, result, progress, 0, *to)


@st.composite
def flights(draw: st.DrawFn) -> list[tuple[str, int, tuple[int, ...]]]:
    """Commands with distinct (sender, receiver, command), each maybe re-sent, maybe answered
    (maybe after an IN_PROGRESS), all interleaved; an event is (kind, which command, data)."""
    keys = draw(
        st.lists(st.tuples(st.sampled_from(SENDERS), st.sampled_from(RECEIVERS),
                           st.sampled_from(COMMANDS)), unique=True, min_size=1, max_size=8)
    )  # fmt: skip
    streams = []
    for k, _ in enumerate(keys):
        events: list[tuple[str, int, tuple[int, ...]]] = [("send", k, (0,))]
        events += [("send", k, (1,))] * draw(st.integers(0, 2))
        if draw(st.booleans()):
            events.append(("ack", k, (5, draw(st.integers(0, 100)))))  # IN_PROGRESS
        if draw(st.booleans()):
            events.append(("ack", k, (draw(st.sampled_from(RESULTS)), 0)))
        streams.append(events)
    merged: list[tuple[str, int, tuple[int, ...]]] = []
    while any(streams):
        live = [s for s in streams if s]
        merged.append(draw(st.sampled_from(live)).pop(0))
    return [(kind, k, (*data, *keys[k][0], *keys[k][1], keys[k][2])) for kind, k, data in merged]


@settings(max_examples=200, deadline=None)
@given(flights())
def test_every_answer_goes_to_its_own_command(events):
    ledger = CommandLedger(frozenset({(1, 50)}))
    want: dict[int, tuple[int | None, int]] = {}
    for t, (kind, k, data) in enumerate(events):
        *head, s0, s1, r0, r1, command = data
        sender, receiver = (s0, s1), (r0, r1)
        if kind == "send":
            ledger.command(float(t), sender, _long(receiver, command, head[0]))
            want.setdefault(k, (None, 1 if head[0] == 0 else 0))
            result, sends = want[k]
            want[k] = (result, sends + (head[0] > 0))
        else:
            result, progress = head
            ledger.ack(float(t), receiver, _ack(command, result, sender, progress))
            if result != 5:
                want[k] = (result, want[k][1])
    ledger.finish()
    rows = ledger.rows
    assert len(rows) == len(want)
    by_key = {(r.sender, r.target, r.command): r for r in rows}
    for kind, k, data in events:
        if kind == "send" and data[0] == 0:
            *_, s0, s1, r0, r1, command = data
            row = by_key[((s0, s1), (r0, r1), command)]
            assert (row.result, row.sends) == want[k]
            assert row.answered_by == (None if row.result is None else (r0, r1))


def test_an_answer_to_someone_else_or_from_elsewhere_answers_nothing():
    ledger = CommandLedger()
    ledger.command(0.0, (255, 190), _long((1, 50), 211))
    ledger.ack(0.1, (1, 50), _ack(211, 0, (255, 191)))  # to another ground station
    ledger.ack(0.2, (1, 1), _ack(211, 0, (255, 190)))  # from the autopilot, not the arm
    ledger.ack(0.3, (1, 50), _ack(176, 0, (255, 190)))  # another command
    assert ledger.rows[0].answer == "no answer"
    ledger.ack(0.4, (1, 50), _ack(211, 5, (255, 190), progress=40))
    assert ledger.rows[0].answer == "no answer (IN_PROGRESS 40%)"
    ledger.ack(0.5, (1, 50), _ack(211, 2, (255, 190)))
    assert ledger.rows[0].answer == "DENIED" and ledger.rows[0].answer_s == 0.5
