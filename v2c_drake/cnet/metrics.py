"""Caption metrics: the coco-caption scores of the paper's Table II, and per-slot command accuracy.

``caption_scores`` runs pycocoevalcap's Bleu (1-4), Meteor, Rouge (ROUGE_L) and Cider offline;
SPICE is not run (it downloads Stanford models). Sentences are tokenised as coco-caption does:
Stanford PTBTokenizer ``-preserveLines -lowerCase`` from pycocoevalcap's own jar, then the same
punctuation tokens are dropped. Unlike ``pycocoevalcap.tokenizer.PTBTokenizer`` we feed the jar
on standard input instead of a temp file inside the package directory (which may be read-only),
so results are identical without writing anywhere. Both the tokenizer and METEOR need ``java``.

METEOR's first use starts one java process (``meteor-1.5.jar``, ~10 s to load its paraphrase
table on 2 CPU cores); it is kept for later calls and closed at exit.
"""

from __future__ import annotations

import atexit
import shutil
import subprocess
import threading
from collections.abc import Hashable, Mapping, Sequence
from pathlib import Path

from v2c_drake.commands import CommandError, parse
from v2c_drake.errors import InputError

SCORE_NAMES = ("Bleu_1", "Bleu_2", "Bleu_3", "Bleu_4", "METEOR", "ROUGE_L", "CIDEr")

_meteor = None
_meteor_lock = threading.Lock()


def _require_java() -> None:
    if shutil.which("java") is None:
        raise RuntimeError("caption metrics need java (PTB tokenizer and METEOR); install a JRE, "
                           "e.g. apt-get install openjdk-17-jre-headless")


def ptb_tokenize(sentences: Sequence[str]) -> list[str]:
    """coco-caption's tokenisation of each sentence: lower case, PTB tokens joined by single
    spaces, punctuation tokens removed (its list, as it applies it)."""
    from pycocoevalcap.tokenizer import ptbtokenizer as ptb

    _require_java()
    if not sentences:
        return []
    jar = Path(ptb.__file__).resolve().parent / ptb.STANFORD_CORENLP_3_4_1_JAR
    text = "".join(s.replace("\r", " ").replace("\n", " ") + "\n" for s in sentences)
    cmd = ["java", "-cp", str(jar), "edu.stanford.nlp.process.PTBTokenizer",
           "-preserveLines", "-lowerCase"]
    proc = subprocess.run(cmd, input=text.encode("utf-8"), capture_output=True, timeout=600)
    out = proc.stdout.decode("utf-8")
    lines = out.split("\n")
    if proc.returncode != 0 or out.count("\n") != len(sentences):
        raise RuntimeError(f"PTBTokenizer failed (exit {proc.returncode}, {out.count(chr(10))} "
                           f"lines for {len(sentences)} sentences): "
                           f"{proc.stderr.decode(errors='replace')[-300:]}")
    return [" ".join(w for w in line.rstrip().split(" ") if w and w not in ptb.PUNCTUATIONS)
            for line in lines[:len(sentences)]]


def _simple_tokenize(sentences: Sequence[str]) -> list[str]:
    return [" ".join(s.lower().split()) for s in sentences]


def _meteor_score(gts: dict, res: dict) -> float:
    """pycocoevalcap's Meteor on one shared java process (restarted once if it has died)."""
    global _meteor
    from pycocoevalcap.meteor.meteor import Meteor

    with _meteor_lock:
        for attempt in range(2):
            if _meteor is None or _meteor.meteor_p.poll() is not None:
                _require_java()
                _meteor = Meteor()
            try:
                score, _ = _meteor.compute_score(gts, res)
                return float(score)
            except (BrokenPipeError, ValueError, OSError):
                close_meteor()
                if attempt:
                    raise
    raise AssertionError("unreachable")


def close_meteor() -> None:
    """Stop the shared METEOR java process, if one is running."""
    global _meteor
    m, _meteor = _meteor, None
    if m is not None:
        try:
            m.meteor_p.stdin.close()
        except OSError:
            pass
        m.meteor_p.kill()
        m.meteor_p.wait()


atexit.register(close_meteor)


def caption_scores(predictions: Mapping[Hashable, str],
                   references: Mapping[Hashable, Sequence[str]],
                   tokenize: str = "ptb") -> dict[str, float]:
    """Corpus-level Bleu_1..Bleu_4, METEOR, ROUGE_L and CIDEr of one predicted sentence per id
    against that id's reference sentences (all in [0, 1] except CIDEr, in [0, 10]).

    ``predictions`` and ``references`` must have the same ids; each id has at least one
    reference. ``tokenize``: "ptb" (coco-caption's, default) or "none" (lower-case and split
    on whitespace only, for pre-tokenised text).
    """
    from pycocoevalcap.bleu.bleu import Bleu
    from pycocoevalcap.cider.cider import Cider
    from pycocoevalcap.rouge.rouge import Rouge

    if set(predictions) != set(references):
        missing = sorted(map(str, set(references) - set(predictions)))[:5]
        extra = sorted(map(str, set(predictions) - set(references)))[:5]
        raise InputError(f"predictions and references differ in ids: missing predictions for "
                         f"{missing}, predictions without references {extra}")
    if not predictions:
        raise InputError("no predictions to score; expected at least one id")
    ids = list(references)
    for i in ids:
        if isinstance(references[i], str) or not references[i]:
            raise InputError(f"references[{i!r}] must be a non-empty list of sentences")
    if tokenize not in ("ptb", "none"):
        raise InputError(f"tokenize {tokenize!r}: expected ptb or none")

    flat = [predictions[i] for i in ids] + [r for i in ids for r in references[i]]
    toks = ptb_tokenize(flat) if tokenize == "ptb" else _simple_tokenize(flat)
    res = {i: [toks[k]] for k, i in enumerate(ids)}
    gts, k = {}, len(ids)
    for i in ids:
        n = len(references[i])
        gts[i] = toks[k:k + n]
        k += n

    bleu, _ = Bleu(4).compute_score(gts, res, verbose=0)
    rouge, _ = Rouge().compute_score(gts, res)
    cider, _ = Cider().compute_score(gts, res)
    meteor = _meteor_score(gts, res)
    scores = {f"Bleu_{n + 1}": float(b) for n, b in enumerate(bleu)}
    scores.update(METEOR=meteor, ROUGE_L=float(rouge), CIDEr=float(cider))
    return scores


def command_accuracy(predictions: Mapping[Hashable, str],
                     references: Mapping[Hashable, str | Sequence[str]]) -> dict[str, float]:
    """Fractions of ids whose predicted command matches the reference: ``exact`` (the whole
    command), and per slot ``hand``, ``verb``, ``object``, ``target``; ``parsed`` is the
    fraction of predictions in the grammar.

    Both sentences are parsed with ``commands.parse``; an unparseable prediction is wrong in
    every slot. A slot absent from both (a wait's object and target) counts as a match.
    References must parse (InputError otherwise); a list of references uses its first.
    """
    if set(predictions) != set(references):
        raise InputError("predictions and references differ in ids")
    if not predictions:
        raise InputError("no predictions to score; expected at least one id")
    hits = dict.fromkeys(("exact", "hand", "verb", "object", "target", "parsed"), 0)
    for i, ref in references.items():
        ref_text = ref if isinstance(ref, str) else ref[0]
        try:
            r = parse(ref_text)
        except CommandError as e:
            raise InputError(f"reference {i!r}: {ref_text!r} is not a command: {e}") from None
        try:
            p = parse(predictions[i])
        except CommandError:
            continue
        hits["parsed"] += 1
        hits["exact"] += p == r
        hits["hand"] += p.hand == r.hand
        hits["verb"] += p.verb == r.verb
        hits["object"] += p.obj == r.obj
        hits["target"] += p.target == r.target
    n = len(references)
    return {k: v / n for k, v in hits.items()}
