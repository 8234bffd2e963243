# rosdep keys mrac_altitude needs that ros/rosdistro does not define.
# Add this file to rosdep once per machine:
#   echo "yaml file://$PWD/rosdep/mrac_altitude.yaml" | \
#     sudo tee /etc/ros/rosdep/sources.list.d/50-mrac-altitude.list && rosdep update
python3-dask-distributed-pip:
  debian:
    pip:
      packages: [distributed]
  fedora:
    pip:
      packages: [distributed]
  osx:
    pip:
      packages: [distributed]
  ubuntu:
    pip:
      packages: [distributed]
python3-pyulog-pip:
  debian:
    pip:
      packages: [pyulog]
  fedora:
    pip:
      packages: [pyulog]
  osx:
    pip:
      packages: [pyulog]
  ubuntu:
    pip:
      packages: [pyulog]
python3-rotorpy-pip:
  debian:
    pip:
      packages: [rotorpy]
  fedora:
    pip:
      packages: [rotorpy]
  osx:
    pip:
      packages: [rotorpy]
  ubuntu:
    pip:
      packages: [rotorpy]
