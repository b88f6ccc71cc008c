"""The command grammar, the robot's task types and the caption vocabulary.

A command is one of::

    <hand> stack <block> on <block>        a block on a block
    <hand> place <graspable> on <plate>    a block or fruit on a plate
    <hand> put <graspable> into <cup>      a block or fruit into a cup
    <hand> wait                            nothing was moved

with ``<hand>`` one of ``righthand``, ``lefthand`` and objects/targets category names from
``labels.py`` (``red_block`` is one word). The verb is fixed by the target's kind: see
``verb_for``. Examples: ``righthand stack red_block on blue_block``,
``lefthand put apple into red_cup``, ``righthand wait``.

The vocabulary is a fixed tuple so that caption-model checkpoints stay valid: word ids never
change unless this file does. Sentences are encoded as words, then ``<eoc>``, then ``<pad>`` up
to ``MAX_WORDS`` (30) ids, as in the paper.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Sequence

from v2c_drake import labels
from v2c_drake.errors import InputError

HANDS: tuple[str, ...] = ("righthand", "lefthand")
VERBS: tuple[str, ...] = ("stack", "place", "put", "wait")
RELATIONS: tuple[str, ...] = ("on", "into")

# verb -> (kind of target it takes, its relation word); ``wait`` takes nothing
_VERB_TARGET_KIND = {"stack": "block", "place": "plate", "put": "cup"}
_VERB_RELATION = {"stack": "on", "place": "on", "put": "into"}
_KIND_VERB = {kind: verb for verb, kind in _VERB_TARGET_KIND.items()}


class CommandError(InputError, ValueError):
    """A sentence that is not a command of the grammar; the message names the offending word."""


def verb_for(target: str) -> str:
    """The verb that moves something onto/into category ``target``: block -> stack,
    plate -> place, cup -> put. Raises CommandError for a fruit or an unknown name."""
    if target not in labels.CATEGORY_NAMES:
        raise CommandError(f"unknown target {target!r}; expected a category: {_names(_targets())}")
    kind = labels.category(target).kind
    if kind not in _KIND_VERB:
        raise CommandError(f"target {target!r} is a {kind}, which cannot be a target; "
                           f"expected a block, plate or cup: {_names(_targets())}")
    return _KIND_VERB[kind]


@dataclasses.dataclass(frozen=True)
class Command:
    """One command sentence; constructing an invalid one raises CommandError.

    ``str(command)`` is the sentence, e.g. ``righthand put apple into red_cup``.
    """

    hand: str
    verb: str
    obj: str | None = None
    relation: str | None = None
    target: str | None = None

    def __post_init__(self) -> None:
        _check(self.hand, self.verb, self.obj, self.relation, self.target, trailing=())

    def __str__(self) -> str:
        return " ".join(w for w in (self.hand, self.verb, self.obj, self.relation, self.target)
                        if w is not None)

    @property
    def words(self) -> tuple[str, ...]:
        return tuple(str(self).split())

    @classmethod
    def move(cls, obj: str, target: str, hand: str = "righthand") -> Command:
        """The command that moves ``obj`` onto/into ``target``, verb and relation from the target."""
        verb = verb_for(target)
        return cls(hand, verb, obj, _VERB_RELATION[verb], target)

    @classmethod
    def wait(cls, hand: str = "righthand") -> Command:
        return cls(hand, "wait")


def parse(sentence: str) -> Command:
    """The Command a sentence spells; words are separated by any whitespace.

    Raises CommandError naming the first offending word and what was expected there.
    """
    if not isinstance(sentence, str):
        raise CommandError(f"a command must be a string, got {type(sentence).__name__}")
    words = sentence.split()
    if not words:
        raise CommandError("empty command; expected '<hand> <verb> [<object> <relation> <target>]'")
    slots = words[:5] + [None] * (5 - min(len(words), 5))
    if len(words) >= 2 and words[1] == "wait":
        # wait takes no object: report the first extra word as such
        _check(words[0], "wait", None, None, None, trailing=tuple(words[2:]))
        return Command(words[0], "wait")
    hand, verb, obj, relation, target = slots
    _check(hand, verb, obj, relation, target, trailing=tuple(words[5:]))
    return Command(hand, verb, obj, relation, target)


def _check(hand, verb, obj, relation, target, trailing: tuple[str, ...]) -> None:
    """Raise CommandError for the first slot that breaks the grammar."""
    if hand is None:
        raise CommandError("missing hand; expected one of righthand, lefthand")
    if hand not in HANDS:
        raise CommandError(f"unknown hand {hand!r}; expected one of {_names(HANDS)}")
    if verb is None:
        raise CommandError(f"missing verb after {hand!r}; expected one of {_names(VERBS)}")
    if verb not in VERBS:
        raise CommandError(f"unknown verb {verb!r} after {hand!r}; expected one of {_names(VERBS)}")
    if verb == "wait":
        extra = [w for w in (obj, relation, target, *trailing) if w is not None]
        if extra:
            raise CommandError(f"unexpected word {extra[0]!r} after 'wait'; wait takes no object")
        return
    kind = _VERB_TARGET_KIND[verb]
    rel = _VERB_RELATION[verb]
    allowed_objs = _blocks() if verb == "stack" else labels.GRASPABLE
    what = "a block" if verb == "stack" else "graspable (a block or fruit)"
    if obj is None:
        raise CommandError(f"missing object after {verb!r}; expected {what}: {_names(allowed_objs)}")
    if obj not in labels.CATEGORY_NAMES:
        raise CommandError(f"unknown object {obj!r} after {verb!r}; expected {what}: "
                           f"{_names(allowed_objs)}")
    if obj not in allowed_objs:
        raise CommandError(f"object {obj!r} of {verb!r} is a {labels.category(obj).kind}; "
                           f"the object of {verb} must be {what}")
    if relation is None:
        raise CommandError(f"missing relation after {obj!r}; {verb} expects {rel!r}")
    if relation != rel:
        raise CommandError(f"wrong relation {relation!r} after {obj!r}; {verb} expects {rel!r}")
    if target is None:
        raise CommandError(f"missing target after {rel!r}; {verb} expects a {kind}: "
                           f"{_names(_of_kind(kind))}")
    if target not in labels.CATEGORY_NAMES:
        raise CommandError(f"unknown target {target!r} after {rel!r}; {verb} expects a {kind}: "
                           f"{_names(_of_kind(kind))}")
    target_kind = labels.category(target).kind
    if target_kind != kind:
        alt = _KIND_VERB.get(target_kind)
        fits = alt is not None and obj != target and (alt != "stack" or obj in _blocks())
        hint = f" (use '{alt} {obj} {_VERB_RELATION[alt]} {target}')" if fits else ""
        raise CommandError(f"target {target!r} of {verb!r} is a {target_kind}; {verb} expects "
                           f"a {kind}{hint}")
    if target == obj:
        raise CommandError(f"target {target!r} is the object itself; expected another {kind}")
    if trailing:
        raise CommandError(f"unexpected trailing word {trailing[0]!r} after the target {target!r}")


def _of_kind(kind: str) -> tuple[str, ...]:
    return tuple(c.name for c in labels.CATEGORIES if c.kind == kind)


def _blocks() -> tuple[str, ...]:
    return _of_kind("block")


def _targets() -> tuple[str, ...]:
    return tuple(c.name for c in labels.CATEGORIES if c.kind in _KIND_VERB)


def _names(words: Iterable[str]) -> str:
    return ", ".join(words)


# ---------------------------------------------------------------------------------------------
# Tasks for the interpreter


@dataclasses.dataclass(frozen=True)
class PickPlace:
    """Pick category ``obj`` and put it ``relation`` (on/into) category ``target``."""

    obj: str
    relation: str
    target: str


@dataclasses.dataclass(frozen=True)
class Idle:
    """Do nothing; ``reason`` says why, for logs."""

    reason: str


Task = PickPlace | Idle


def task_for(command: Command) -> Task:
    """The task a command asks for: ``wait`` -> Idle, anything else -> PickPlace.

    The hand is not part of the task: the robot has one arm.
    """
    if command.verb == "wait":
        return Idle("the demonstration moved nothing (wait)")
    return PickPlace(command.obj, command.relation, command.target)


# ---------------------------------------------------------------------------------------------
# The vocabulary

PAD, BOS, EOC, UNK = "<pad>", "<bos>", "<eoc>", "<unk>"
SPECIALS: tuple[str, ...] = (PAD, BOS, EOC, UNK)
MAX_WORDS = 30  # ids per encoded sentence: words, <eoc>, then <pad>

VOCABULARY: tuple[str, ...] = (*SPECIALS, *HANDS, *VERBS, *RELATIONS, *labels.CATEGORY_NAMES)
PAD_ID, BOS_ID, EOC_ID, UNK_ID = 0, 1, 2, 3


class Vocabulary:
    """Word <-> id maps over a tuple of words whose first four are ``SPECIALS``.

    ``VOCAB`` (over ``VOCABULARY``) is the project's.
    """

    def __init__(self, words: Sequence[str]):
        words = tuple(words)
        if words[:4] != SPECIALS:
            raise ValueError(f"a vocabulary starts with {SPECIALS}, got {words[:4]}")
        if len(set(words)) != len(words):
            raise ValueError("vocabulary words must be unique")
        self.words = words
        self._ids = {w: i for i, w in enumerate(words)}

    def __len__(self) -> int:
        return len(self.words)

    def __eq__(self, other) -> bool:
        return isinstance(other, Vocabulary) and self.words == other.words

    def id(self, word: str) -> int:
        return self._ids.get(word, UNK_ID)

    def encode(self, sentence: str, max_len: int = MAX_WORDS) -> list[int]:
        """``max_len`` ids: the words (unknown ones as <unk>), <eoc>, then <pad>.

        Raises InputError if the sentence has more than ``max_len - 1`` words.
        """
        words = sentence.split()
        if len(words) > max_len - 1:
            raise InputError(f"sentence {sentence!r} has {len(words)} words; at most "
                             f"{max_len - 1} fit in {max_len} ids with the end-of-command word")
        ids = [self.id(w) for w in words] + [EOC_ID]
        return ids + [PAD_ID] * (max_len - len(ids))

    def decode(self, ids: Iterable[int]) -> str:
        """The words of ``ids`` up to the first <eoc>; <pad> and <bos> are skipped."""
        out = []
        for i in ids:
            i = int(i)
            if i == EOC_ID:
                break
            if i in (PAD_ID, BOS_ID):
                continue
            out.append(self.words[i] if 0 <= i < len(self.words) else UNK)
        return " ".join(out)


VOCAB = Vocabulary(VOCABULARY)


def encode(sentence: str, max_len: int = MAX_WORDS) -> list[int]:
    """``max_len`` ids of ``sentence`` in the project vocabulary: words, <eoc>, <pad>..."""
    return VOCAB.encode(sentence, max_len)


def decode(ids: Iterable[int]) -> str:
    """The sentence of ``ids`` in the project vocabulary, stopping at <eoc>."""
    return VOCAB.decode(ids)


def interpret(sentence: str, on_table: Iterable[str]) -> Task:
    """The task a captioned sentence asks of the robot, given the categories seen on the table.

    Anything that cannot be carried out safely becomes ``Idle`` with the reason, never motion:
    a sentence outside the grammar (unknown word, a relation that does not fit its target, such
    as stacking onto a cup), a ``wait``, an object or target the robot camera does not see.
    """
    try:
        command = parse(sentence)
    except CommandError as error:
        return Idle(f"not understood: {error}")
    task = task_for(command)
    if isinstance(task, Idle):
        return task
    seen = set(on_table)
    for role, name in (("object", task.obj), ("target", task.target)):
        if name not in seen:
            return Idle(f"the robot camera sees no {name} (the {role})")
    return task
