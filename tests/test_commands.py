"""The command grammar, task types and the vocabulary."""

import pytest

from v2c_drake import commands, labels
from v2c_drake.commands import (
    EOC_ID, PAD_ID, VOCABULARY, Command, CommandError, Idle, PickPlace, decode, encode, parse,
    task_for, verb_for,
)
from v2c_drake.errors import InputError

VALID = [
    "righthand stack red_block on blue_block",
    "lefthand stack orange_block on pink_block",
    "righthand place apple on green_plate",
    "lefthand place yellow_block on red_plate",
    "righthand put kiwi into blue_cup",
    "lefthand put purple_block into red_cup",
    "righthand wait",
    "lefthand wait",
]


@pytest.mark.parametrize("sentence", VALID)
def test_round_trip(sentence):
    c = parse(sentence)
    assert str(c) == sentence
    assert parse(str(c)) == c
    assert decode(encode(sentence)) == sentence


def test_fields():
    c = parse("lefthand put apple into red_cup")
    assert c == Command("lefthand", "put", "apple", "into", "red_cup")
    assert parse("righthand wait") == Command("righthand", "wait")
    assert parse("  righthand   stack red_block on blue_block \n") == Command.move(
        "red_block", "blue_block")


def test_every_verb_and_category_combination():
    n = 0
    for hand in commands.HANDS:
        for obj in labels.GRASPABLE:
            for target in labels.CATEGORY_NAMES:
                kind = labels.category(target).kind
                if kind == "fruit" or target == obj or (kind == "block" and
                                                        labels.category(obj).kind != "block"):
                    continue
                c = Command.move(obj, target, hand)
                assert c.verb == {"block": "stack", "plate": "place", "cup": "put"}[kind]
                assert parse(str(c)) == c
                n += 1
    assert n > 100


def test_verb_for():
    assert verb_for("red_block") == "stack"
    assert verb_for("blue_plate") == "place"
    assert verb_for("red_cup") == "put"
    with pytest.raises(CommandError, match="'apple'"):
        verb_for("apple")
    with pytest.raises(CommandError, match="'table'"):
        verb_for("table")


@pytest.mark.parametrize("sentence, word", [
    ("bothhand stack red_block on blue_block", "bothhand"),
    ("righthand grab red_block on blue_block", "grab"),
    ("righthand stack banana on blue_block", "banana"),
    ("righthand stack red_block on blue_thing", "blue_thing"),
    ("righthand stack red_block on red_plate", "red_plate"),   # stack onto a plate
    ("righthand put apple into red_block", "red_block"),      # put into a block
    ("righthand place apple on red_cup", "red_cup"),          # place onto a cup
    ("righthand stack apple on red_block", "apple"),          # stack a fruit
    ("righthand put red_cup into blue_cup", "red_cup"),       # a cup is not graspable
    ("righthand wait red_block", "red_block"),                # wait with an object
    ("righthand stack red_block on", "'on'"),                 # missing target
    ("righthand stack red_block", "red_block"),               # missing relation
    ("righthand put apple on red_cup", "'on'"),               # wrong relation
    ("righthand place apple into red_plate", "'into'"),       # wrong relation
    ("righthand stack red_block on blue_block now", "now"),   # trailing word
    ("righthand wait now please", "now"),
    ("righthand stack red_block on red_block", "red_block"),
    ("righthand", "verb"),
    ("", "empty"),
])
def test_rejects(sentence, word):
    with pytest.raises(CommandError, match=word) as info:
        parse(sentence)
    assert isinstance(info.value, ValueError) and isinstance(info.value, InputError)
    assert "\n" not in str(info.value)


def test_command_constructor_validates():
    with pytest.raises(CommandError, match="red_plate"):
        Command("righthand", "stack", "red_block", "on", "red_plate")
    with pytest.raises(CommandError, match="apple"):
        Command("righthand", "wait", "apple")


def test_tasks():
    assert task_for(parse("righthand put apple into red_cup")) == PickPlace("apple", "into", "red_cup")
    assert task_for(parse("lefthand stack red_block on blue_block")) == PickPlace(
        "red_block", "on", "blue_block")
    t = task_for(parse("righthand wait"))
    assert isinstance(t, Idle) and t.reason
    assert isinstance(t, commands.Task)


def test_vocabulary_is_fixed():
    assert VOCABULARY[:4] == ("<pad>", "<bos>", "<eoc>", "<unk>")
    assert VOCABULARY[4:6] == ("righthand", "lefthand")
    assert VOCABULARY[6:10] == ("stack", "place", "put", "wait")
    assert VOCABULARY[10:12] == ("on", "into")
    assert VOCABULARY[12:] == labels.CATEGORY_NAMES
    assert len(VOCABULARY) == 29 == len(set(VOCABULARY))


def test_encode_decode():
    ids = encode("righthand put apple into red_cup")
    assert len(ids) == 30
    assert ids[:6] == [4, 8, VOCABULARY.index("apple"), 11, VOCABULARY.index("red_cup"), EOC_ID]
    assert ids[6:] == [PAD_ID] * 24
    assert encode("righthand wait", max_len=5) == [4, 9, EOC_ID, PAD_ID, PAD_ID]
    assert encode("righthand juggle")[1] == commands.UNK_ID
    assert decode([4, 9, EOC_ID, 5, 6]) == "righthand wait"
    assert decode([1, 4, 9]) == "righthand wait"  # no <eoc>: all words, <bos> skipped
    with pytest.raises(InputError, match="30 words"):
        encode(" ".join(["wait"] * 30))

