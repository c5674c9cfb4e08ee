"""The mission command language: sentences to behavior sequences, and clear errors."""

from __future__ import annotations

import pytest

from omnideep.navigation.language import MissionParseError, parse_mission
from omnideep.navigation.missions import MissionStep, Until


def kinds(text):
    return [(s.kind, s.until, s.ordinal, s.side) for s in parse_mission(text)]


def test_thesis_example_merges_the_corridor_into_the_enter_behavior():
    (step,) = parse_mission("Follow the corridor and enter the second room on the left.")
    assert (step.kind, step.ordinal, step.side) == ("enter_room", 2, "left")
    assert step.text == "follow the corridor and enter the second room on the left"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("get out of the room", [("get_out_of_room", None, None, "any")]),
        (
            "leave the room and follow the corridor until the end",
            [
                ("get_out_of_room", None, None, "any"),
                ("follow_corridor", Until("wall"), None, "any"),
            ],
        ),
        (
            "follow the corridor until the next door on the right, then enter the room on the right",
            [
                ("follow_corridor", Until("door", 1, "right"), None, "any"),
                ("enter_room", None, None, "right"),
            ],
        ),
        (
            "follow the corridor until the third door",
            [("follow_corridor", Until("door", 3, "any"), None, "any")],
        ),
        (
            "go through the doorway and then follow the hallway until a wall",
            [
                ("traverse_doorway", None, None, "any"),
                ("follow_hallway", Until("wall"), None, "any"),
            ],
        ),
        ("enter the room at the right doorway", [("enter_room", None, None, "right")]),
        (
            "exit; traverse the door",
            [("get_out_of_room", None, None, "any"), ("traverse_doorway", None, None, "any")],
        ),
        ("follow the corridor", [("follow_corridor", None, None, "any")]),
        ("enter the 1st room on your left", [("enter_room", None, 1, "left")]),
    ],
)
def test_sentences(text, expected):
    assert kinds(text) == expected


def test_steps_describe_themselves():
    assert (
        MissionStep("enter_room", ordinal=2, side="left").describe()
        == "enter the second room on the left"
    )
    assert MissionStep("follow_corridor").describe() == "follow the corridor until the end"


@pytest.mark.parametrize(
    "text, word, position, hint",
    [
        ("follow the kitchen", "kitchen", 2, "'corridor' or 'hallway'"),
        ("jump over the table", "jump", 0, "a behavior"),
        ("follow the corridor enter the room", "enter", 3, "'and', 'then'"),
        ("enter the second", "", 3, "'room'"),
        ("follow the corridor until the moon", "moon", 5, "'the end'"),
        ("follow the hallway until the next door", "", 7, "a wall"),
        ("enter the room on the top", "top", 5, "'left' or 'right'"),
        ("", "", 0, "a behavior"),
    ],
)
def test_errors_name_the_word(text, word, position, hint):
    with pytest.raises(MissionParseError) as info:
        parse_mission(text)
    e = info.value
    assert e.word == word and e.position == position
    assert hint in str(e)
    if word:
        assert repr(word) in str(e)


def test_non_string_is_a_type_error():
    with pytest.raises(TypeError, match="str"):
        parse_mission(["follow"])
