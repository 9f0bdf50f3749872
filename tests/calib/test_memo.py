"""calib.memo: the bounded memo drops the least recently used, and the array key is of the contents."""
import numpy as np

from calib.memo import BoundedMemo, array_key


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
