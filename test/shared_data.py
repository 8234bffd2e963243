"""Where the shared real data lies: ../shared beside the repository root (a checkout)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def shared_dir(name: str) -> Path:
    """
    ../shared/NAME relative to the repository root, else beside the main checkout.

    A git worktree's root holds a ``.git`` file naming the main repository's
    git directory (``gitdir: MAIN/.git/worktrees/NAME``); its data sits beside
    MAIN.  Returns the first candidate that exists (else the first).
    """
    candidates = [ROOT.parent / 'shared' / name]
    dot_git = ROOT / '.git'
    if dot_git.is_file():
        text = dot_git.read_text(encoding='utf-8', errors='replace').strip()
        if text.startswith('gitdir:'):
            gitdir = Path(text.split(':', 1)[1].strip())
            if 'worktrees' in gitdir.parts:
                main = Path(*gitdir.parts[:gitdir.parts.index('worktrees')]).parent
                candidates.append(main.parent / 'shared' / name)
    return next((c for c in candidates if c.is_dir()), candidates[0])
