"""The IIT-V2C annotation reader and writer, on the real train/test split."""

from pathlib import Path

import pytest

from v2c_drake.data.iit_v2c import Clip, read_annotations, write_annotations
from v2c_drake.errors import InputError

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "iit-v2c"
if not DATA.is_dir():
    DATA = Path("/work/shared/data/iit-v2c")
TRAIN, TEST = DATA / "train.txt", DATA / "test.txt"

needs_data = pytest.mark.skipif(not TRAIN.is_file(), reason="IIT-V2C annotations not present")


@needs_data
def test_real_files():
    train, test = read_annotations(TRAIN), read_annotations(TEST)
    assert len(train) == 7699
    assert len(test) == 3301
    for c in train[:50] + test[:50]:
        assert isinstance(c.clip_id, str) and isinstance(c.command, str)
        assert isinstance(c.first_frame, int) and isinstance(c.last_frame, int)
        assert 0 <= c.first_frame <= c.last_frame
    assert train[0] == Clip("P45_webcam01_P45_juice_22", 1638, 1672, "garbage")
    assert train[1] == Clip("P28_cam02_P28_sandwich_12", 938, 1015, "righthand scoop butter")
    assert train[-1] == Clip("P13_webcam01_P13_friedegg_25", 2522, 2543, "lefthand carry handle")
    assert test[0] == Clip("P37_webcam01_P37_pancake_2", 30, 62, "bothhand open egg carton")
    assert test[-1] == Clip("P04_webcam01_P04_milk_5", 195, 213, "righthand move cup")
    assert not {c.clip_id for c in train} & {c.clip_id for c in test}


@needs_data
@pytest.mark.parametrize("name", ["train.txt", "test.txt"])
def test_writer_reproduces_real_files(tmp_path, name):
    clips = read_annotations(DATA / name)
    out = tmp_path / name
    write_annotations(out, clips)
    assert read_annotations(out) == clips
    assert out.read_bytes() == (DATA / name).read_bytes()  # the published files are canonical
    assert [p.name for p in tmp_path.iterdir()] == [name]  # no temp file left behind


def test_tolerant_reading(tmp_path):
    p = tmp_path / "a.txt"
    p.write_bytes(b"clip_a  \r\n3 9 \r\nrighthand  stack red_block on blue_block\r\n\r\n\n"
                  b"clip_b\n0 0\nrighthand wait")  # CRLF, trailing spaces, no final blank line
    assert read_annotations(p) == [
        Clip("clip_a", 3, 9, "righthand stack red_block on blue_block"),
        Clip("clip_b", 0, 0, "righthand wait"),
    ]
    write_annotations(p, read_annotations(p))
    assert p.read_text() == ("clip_a\n3 9\nrighthand stack red_block on blue_block\n\n"
                             "clip_b\n0 0\nrighthand wait\n\n")


@pytest.mark.parametrize("text, line, what", [
    ("a\n1 2\ncmd\n\nb\n1 x\ncmd\n\n", 6, "frames line"),
    ("a\n5 2\ncmd\n\n", 2, "after last frame"),
    ("a\n1 2\n\n", 1, "cut short"),
    ("a\n1 2\ncmd\n\nb\n3 4", 5, "cut short"),
    ("a\n1 2\ncmd\nextra\n\n", 4, "blank line"),
    ("a b\n1 2\ncmd\n\n", 1, "whitespace"),
    ("a\n1 2\ncmd\n\na\n3 4\ncmd\n\n", 5, "repeats"),
    ("a\n-1 2\ncmd\n\n", 2, "non-negative"),
])
def test_malformed(tmp_path, text, line, what):
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(InputError, match=what) as info:
        read_annotations(p)
    assert str(info.value).startswith(f"{p}:{line}:")


def test_missing_and_binary_files(tmp_path):
    with pytest.raises(InputError, match="no such"):
        read_annotations(tmp_path / "none.txt")
    p = tmp_path / "bin.txt"
    p.write_bytes(b"\xff\xfe\x00a")
    with pytest.raises(InputError, match="UTF-8"):
        read_annotations(p)


def test_writer_rejects_bad_clips(tmp_path):
    with pytest.raises(InputError, match="whitespace"):
        write_annotations(tmp_path / "x.txt", [Clip("a b", 0, 1, "wait")])
    with pytest.raises(InputError, match="empty command"):
        write_annotations(tmp_path / "x.txt", [Clip("a", 0, 1, " ")])
    assert not (tmp_path / "x.txt").exists()
