"""The generated block of a docs page: the text between two markers, replaced in place."""

from pathlib import Path


def replace_block(path: Path, begin: str, end: str, block: str,
                  default: str = '') -> None:
    """
    Put ``block`` (which starts with ``begin`` and ends with ``end``) into ``path``.

    The text between the markers is replaced; without them the block is
    appended, to ``default`` when the file does not exist yet.
    """
    text = path.read_text() if path.exists() else default
    if begin in text and end in text:
        head, rest = text.split(begin, 1)
        text = head + block + rest.split(end, 1)[1]
    else:
        text = text.rstrip('\n') + '\n\n' + block + '\n'
    path.write_text(text)
