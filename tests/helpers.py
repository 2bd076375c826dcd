"""Helpers shared by the tests (imported as ``from helpers import ...``; pytest puts tests/ on the path)."""


def one_line_error(result, *needles):
    """Assert a CLI result is a bad-input exit (status 2) with one line on stderr holding every needle."""
    assert result.exit_code == 2, result.output
    err = result.stderr.strip()
    assert "\n" not in err and "Traceback" not in err, err
    for needle in needles:
        assert needle in err, err
    return err
