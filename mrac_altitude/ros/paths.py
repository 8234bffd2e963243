"""Where the package's shipped files are: installed share/ first, then the source tree."""

from pathlib import Path


def share_file(*parts: str) -> str:
    """Path of share/mrac_altitude/<parts> in an install, else <repo>/<parts>."""
    try:
        from ament_index_python.packages import get_package_share_directory
        candidate = Path(get_package_share_directory('mrac_altitude')).joinpath(*parts)
        if candidate.exists():
            return str(candidate)
    except (ImportError, LookupError, ValueError, OSError):
        pass
    return str(Path(__file__).resolve().parents[2].joinpath(*parts))
