"""File names made from text that clients send (request ids)."""

SAFE_CHARACTERS = '-_.'


def safe_name(text, fallback):
    """``text`` as one path component: every character other than a letter, a digit or
    ``-_.`` becomes ``_``; an empty result, ``.`` or ``..`` gives ``fallback``.

    ``safe_name('goal 1/a', 'goal') == 'goal_1_a'``; ``safe_name('', 'goal') == 'goal'``.
    """
    name = ''.join(c if c.isalnum() or c in SAFE_CHARACTERS else '_' for c in str(text))
    return name if name.strip('.') else fallback
