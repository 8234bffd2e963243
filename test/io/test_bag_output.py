"""The recorder's output rule (io.outputs.check_bag_output): a new path or an empty directory."""

from mrac_altitude.io.outputs import check_bag_output, OutputError
import pytest


def test_a_new_path_is_taken_and_an_empty_directory_is_replaced(tmp_path):
    check_bag_output(tmp_path / 'bag')
    empty = tmp_path / 'empty'
    empty.mkdir()
    check_bag_output(empty)
    assert not empty.exists()           # the bag is made in its place


@pytest.mark.parametrize('make', ['file', 'full_dir', 'dangling_link'])
def test_anything_else_is_refused_and_left_as_it_was(tmp_path, make):
    path = tmp_path / 'out'
    if make == 'file':
        path.write_text('keep')
    elif make == 'full_dir':
        path.mkdir()
        (path / 'x').write_text('keep')
    else:
        path.symlink_to(tmp_path / 'nowhere')
    with pytest.raises(OutputError, match='exists already and is not an empty directory'):
        check_bag_output(path)
    assert path.is_symlink() or path.exists()
