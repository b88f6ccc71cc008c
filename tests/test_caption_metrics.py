"""The coco-caption wrapper and per-slot command accuracy (needs java)."""

import math
import shutil

import pytest

from v2c_drake.cnet import metrics
from v2c_drake.cnet.metrics import SCORE_NAMES, caption_scores, command_accuracy, ptb_tokenize
from v2c_drake.errors import InputError

needs_java = pytest.mark.skipif(shutil.which("java") is None, reason="java not installed")

REFS = {
    "c1": ["righthand stack red_block on blue_block"],
    "c2": ["lefthand put apple into red_cup"],
    "c3": ["righthand place kiwi on green_plate"],
    "c4": ["righthand wait"],
    "c5": ["lefthand stack pink_block on yellow_block"],
}
PREDS = {
    "c1": "righthand stack red_block on blue_block",
    "c2": "lefthand put apple into blue_cup",
    "c3": "righthand place kiwi on",
    "c4": "lefthand wait",
    "c5": "lefthand stack yellow_block on pink_block",
}


@needs_java
def test_ptb_tokenize_matches_coco_caption():
    assert ptb_tokenize(["RightHand put apple, into red_cup.", "", "a (b) c's"]) == [
        "righthand put apple into red_cup", "", "a -lrb- b -rrb- c 's"]


@needs_java
def test_agrees_with_pycocoevalcap():
    from pycocoevalcap.bleu.bleu import Bleu
    from pycocoevalcap.cider.cider import Cider
    from pycocoevalcap.meteor.meteor import Meteor
    from pycocoevalcap.rouge.rouge import Rouge

    ours = caption_scores(PREDS, REFS)
    assert list(ours) == list(SCORE_NAMES)
    gts, res = REFS, {k: [v] for k, v in PREDS.items()}  # already lower case, no punctuation
    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    # pycocoevalcap's Meteor object, the java process caption_scores started (one start: ~10 s)
    assert isinstance(metrics._meteor, Meteor)
    direct_meteor, _ = metrics._meteor.compute_score(gts, res)
    direct = {f"Bleu_{i + 1}": b for i, b in enumerate(bleu)}
    direct["METEOR"] = direct_meteor
    direct["ROUGE_L"] = Rouge().compute_score(gts, res)[0]
    direct["CIDEr"] = Cider().compute_score(gts, res)[0]
    for name in SCORE_NAMES:
        assert math.isclose(ours[name], direct[name], rel_tol=1e-9, abs_tol=1e-12), name
    assert 0 < ours["Bleu_4"] < 1 and 0 < ours["METEOR"] < 1 and ours["CIDEr"] > 0
    assert caption_scores(PREDS, REFS, tokenize="none") == ours


@needs_java
def test_perfect_prediction():
    perfect = {k: v[0] for k, v in REFS.items()}
    s = caption_scores(perfect, REFS)
    for n in range(1, 5):
        assert math.isclose(s[f"Bleu_{n}"], 1.0, rel_tol=1e-6)
    assert math.isclose(s["ROUGE_L"], 1.0) and s["METEOR"] > 0.99
    # punctuation and case are tokenised away, as coco-caption does
    shouted = {k: v.upper() + "." for k, v in perfect.items()}
    assert math.isclose(caption_scores(shouted, REFS)["Bleu_4"], 1.0, rel_tol=1e-6)


def test_bad_ids():
    with pytest.raises(InputError, match="c5"):
        caption_scores({k: v for k, v in PREDS.items() if k != "c5"}, REFS)
    with pytest.raises(InputError, match="list"):
        caption_scores({"a": "x"}, {"a": "x"})


def test_command_accuracy():
    refs = {k: v[0] for k, v in REFS.items()}
    acc = command_accuracy(PREDS, refs)
    # c1 exact; c2 wrong target; c3 unparseable (wrong everywhere); c4 wrong hand; c5 swapped
    assert acc == {"exact": 1 / 5, "hand": 3 / 5, "verb": 4 / 5, "object": 3 / 5,
                   "target": 2 / 5, "parsed": 4 / 5}
    assert command_accuracy(refs, REFS)["exact"] == 1.0  # a list of references uses its first
    with pytest.raises(InputError, match="garbage"):
        command_accuracy({"x": "righthand wait"}, {"x": "garbage"})


def teardown_module():
    metrics.close_meteor()
