"""calib.memo: the bounded memo drops the least recently used, and the array key is of the contents."""
import numpy as np

from calib.memo import ArrayMemo, BoundedMemo, array_key


def test_the_least_recently_used_is_dropped_first():
    m = BoundedMemo(2)
    m.put("a", 1)
    m.put("b", 2)
    assert m.get("a") == 1          # "a" is now the most recent
    m.put("c", 3)
    assert "b" not in m and m.get("a") == 1 and m.get("c") == 3 and len(m) == 2
    assert m.get("b", "none") == "none"
    m.clear()
    assert len(m) == 0


def test_the_key_is_the_arrays_contents_shape_dtype_and_arguments():
    a = np.arange(12, dtype=np.uint16).reshape(3, 4)
    assert array_key(a) == array_key(a.copy()) == array_key(np.asfortranarray(a))
    assert array_key(a) != array_key(a.reshape(4, 3)) != array_key(a.astype(np.int16))
    b = a.copy()
    b[1, 1] += 1
    assert array_key(a) != array_key(b) and array_key(a, 1) != array_key(a, 2)


def test_the_array_memo_returns_only_an_equal_arrays_result(monkeypatch):
    """A checksum that two arrays share must not hand one the other's result: the kept copy is
    compared. Made to fail by returning the checksum's hit unchecked."""
    from calib import memo
    m = ArrayMemo(2)
    a = np.arange(12, dtype=np.uint16).reshape(3, 4)
    m.put(a, "a's")
    assert m.get(a.copy()) == "a's" and m.get(np.asfortranarray(a)) == "a's"
    assert m.get(a.astype(np.int16)) is None and m.get(a.reshape(4, 3), "none") == "none"
    a[0, 0] = 7                                  # the caller's array changes: the kept copy does not
    assert m.get(a) is None
    b = np.arange(12, dtype=np.uint16).reshape(3, 4)
    b[2, 3] = 99
    monkeypatch.setattr(memo.ArrayMemo, "_key", staticmethod(lambda x: (x.shape, x.dtype.str, 0)))  # one checksum
    m.put(b, "b's")
    c = b.copy()
    c[1, 1] += 1
    assert m.get(b) == "b's" and m.get(c) is None
    assert len(m) == 2
    m.clear()
    assert len(m) == 0


def test_the_array_memo_makes_a_result_once_per_array():
    """``ArrayMemo.kept``: ``make`` runs on a miss alone, and an equal array (another object) gets
    the kept result. Made to fail by making on every call."""
    memo, made = ArrayMemo(2), []
    a = np.arange(12, dtype=np.uint16).reshape(3, 4)
    assert memo.kept(a, lambda: made.append(1) or "first") == "first"
    assert memo.kept(a.copy(), lambda: made.append(1) or "again") == "first"
    assert memo.kept(a + 1, lambda: made.append(1) or "other") == "other"
    assert len(made) == 2 and memo.get(a) == "first"
