"""A small command language for missions: English sentences to :class:`MissionStep` lists.

Grammar (case-insensitive; commas, periods and semicolons separate clauses like "and"/"then")::

    mission  := clause (sep clause)*            sep := "and" | "then" | "and then" | "," | "." | ";"
    clause   := follow | enter | getout | traverse
    follow   := ("follow" | "go along" | "go down" | "drive along") [det] place [until]
    place    := "corridor" | "hallway" | "hall" | "open space"
    until    := "until" (["the"] "end" | [det] [ordinal] ("door" | "doorway") [side] | [det] "wall")
    enter    := ("enter" | "go into") [det] [ordinal] "room" [side]
    getout   := ("get out" | "go out") ["of" det "room"] | ("leave" | "exit") [det "room"]
    traverse := ("traverse" | "cross" | "go through" | "pass" ["through"]) [det] ("door" | "doorway")
    side     := ("on" | "to" | "at") det ("left" | "right") [("side" | "door" | "doorway")]
    ordinal  := "next" | "first" | ... | "fifth" | "1st" | ... | "5th"
    det      := "the" | "a" | "this" | "your"

Meaning: a bare ``follow the corridor`` runs until the corridor's end, except right before
``enter the N-th room``: that behavior follows the corridor to the N-th door itself, so the
bare follow merges into it ("follow the corridor and enter the second room on the left" is
one high-level behavior: corridor following until the second door on the left, then door
passing). Anything else raises :class:`MissionParseError` naming the word it stopped at.
"""

from __future__ import annotations

import re

from omnideep.navigation.missions import MissionStep, Until

__all__ = ["MissionParseError", "parse_mission"]

_ORDINALS = {
    "next": 1, "first": 1, "1st": 1, "second": 2, "2nd": 2, "third": 3, "3rd": 3,
    "fourth": 4, "4th": 4, "fifth": 5, "5th": 5,
}  # fmt: skip
_DETERMINERS = ("the", "a", "this", "your")
_CLAUSE_STARTS = (
    "follow",
    "go",
    "drive",
    "enter",
    "get",
    "leave",
    "exit",
    "traverse",
    "cross",
    "pass",
)


class MissionParseError(ValueError):
    """A mission sentence that does not parse.

    Attributes:
        word: the word the parser stopped at ("" at the end of the sentence).
        position: its index among the sentence's words.
        expected: what would have been accepted there.
    """

    def __init__(self, text: str, words: list[str], position: int, expected: str) -> None:
        self.word = words[position] if position < len(words) else ""
        self.position = position
        self.expected = expected
        where = f"word {position + 1} {self.word!r}" if self.word else "the end of the sentence"
        context = " ".join([*words[:position], f">>{self.word}<<"])
        super().__init__(
            f"cannot parse mission {text!r} at {where} ({context}): expected {expected}"
        )


class _Parser:
    def __init__(self, text: str) -> None:
        self.text = text
        self.words = re.findall(r"[a-z0-9]+|[,.;]", text.lower())
        self.i = 0

    # -- token helpers
    def peek(self, k: int = 0) -> str:
        j = self.i + k
        return self.words[j] if j < len(self.words) else ""

    def accept(self, *options: str) -> str | None:
        """Consume one of ``options`` (each may be several words) and return it, or None."""
        for o in options:
            parts = o.split()
            if self.words[self.i : self.i + len(parts)] == parts:
                self.i += len(parts)
                return o
        return None

    def expect(self, *options: str, what: str | None = None) -> str:
        got = self.accept(*options)
        if got is None:
            self.fail(what or " or ".join(repr(o) for o in options))
        return got

    def fail(self, expected: str) -> None:
        raise MissionParseError(self.text, self.words, self.i, expected)

    def det(self) -> None:
        self.accept(*_DETERMINERS)

    def ordinal(self) -> int | None:
        w = self.accept(*_ORDINALS)
        return None if w is None else _ORDINALS[w]

    def side(self) -> str | None:
        if self.accept("on", "to", "at") is None:
            return None
        self.det()
        s = self.expect("left", "right")
        self.accept("side", "doorway", "door", "hand side")
        return s

    # -- grammar
    def mission(self) -> list[MissionStep]:
        if not self.words:
            self.fail("a behavior (" + ", ".join(_CLAUSE_STARTS) + ")")
        steps = [self.clause()]
        while self.i < len(self.words):
            sep = self.accept("and then", "and", "then", ",", ".", ";")
            if sep is None:
                self.fail("'and', 'then' or a comma between behaviors")
            while self.accept("and then", "and", "then", ",", ".", ";"):
                pass
            if self.i >= len(self.words):
                break
            steps.append(self.clause())
        return _merge(steps)

    def clause(self) -> MissionStep:
        start = self.i
        if self.accept("follow", "go along", "go down", "drive along", "drive down"):
            step = self.follow()
        elif self.accept("enter", "go into"):
            step = self.enter()
        elif self.accept("get out", "go out"):
            if self.accept("of"):
                self.det()
                self.expect("room")
            step = MissionStep("get_out_of_room")
        elif self.accept("leave", "exit"):
            if self.peek() in _DETERMINERS or self.peek() == "room":
                self.det()
                self.expect("room")
            step = MissionStep("get_out_of_room")
        elif self.accept("traverse", "cross", "go through", "pass through", "pass"):
            self.det()
            self.expect("doorway", "door")
            step = MissionStep("traverse_doorway")
        else:
            self.fail(
                "a behavior: 'follow the corridor', 'follow the hallway', 'enter the room', "
                "'get out of the room' or 'traverse the doorway'"
            )
            raise AssertionError  # unreachable
        text = " ".join(self.words[start : self.i])
        return MissionStep(step.kind, step.until, step.ordinal, step.side, text)

    def follow(self) -> MissionStep:
        self.det()
        place = self.expect(
            "corridor", "hallway", "hall", "open space", what="'corridor' or 'hallway'"
        )
        until = self.until() if self.accept("until", "till") else None
        if place == "corridor":
            return MissionStep("follow_corridor", until)
        if until is not None and until.what != "wall":
            self.fail("'a wall' (a hallway is followed until a wall)")
        return MissionStep("follow_hallway", Until("wall"))

    def until(self) -> Until:
        self.accept("you reach", "reaching")
        self.det()
        if self.accept("end"):
            self.accept("of the corridor")
            return Until("wall")
        if self.accept("wall"):
            return Until("wall")
        n = self.ordinal() or 1
        self.expect(
            "door",
            "doorway",
            what="'the end', 'a wall' or '[the] [next|first|second|...] door [on the left|right]'",
        )
        return Until("door", n, self.side() or "any")

    def enter(self) -> MissionStep:
        self.det()
        n = self.ordinal()
        self.expect("room", what="'room' (optionally after 'next', 'first', 'second', ...)")
        side = self.side() or "any"
        return MissionStep("enter_room", ordinal=n, side=side)


def _merge(steps: list[MissionStep]) -> list[MissionStep]:
    """A bare "follow the corridor" right before "enter the N-th room" merges into it."""
    out: list[MissionStep] = []
    for s in steps:
        if (
            s.kind == "enter_room"
            and out
            and out[-1].kind == "follow_corridor"
            and out[-1].until is None
        ):
            prev = out.pop()
            s = MissionStep(
                "enter_room", ordinal=s.ordinal or 1, side=s.side, text=f"{prev.text} and {s.text}"
            )
        out.append(s)
    return out


def parse_mission(text: str) -> list[MissionStep]:
    """The mission steps of a sentence.

    Args:
        text: e.g. ``"follow the corridor and enter the second room on the left"``.

    Raises:
        MissionParseError: naming the word (and its position) that does not fit the grammar.
    """
    if not isinstance(text, str):
        raise TypeError(f"mission must be a str, got {type(text).__name__}")
    return _Parser(text).mission()
