"""What the command line said on stderr, for the tests of its refusals."""


def error_line(capsys) -> str:
    """The one ``kinectnet…`` line on stderr since the last read (asserts there is exactly one)."""
    err = capsys.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.startswith("kinectnet")]
    assert len(lines) == 1, err
    return lines[0]
