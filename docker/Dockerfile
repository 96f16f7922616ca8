# cnc_friction on a full ROS 2 Jazzy install: colcon build, then `ros2 run`.
# Build from the repository root (see docker/README.md):
#   docker build -f docker/Dockerfile -t cnc_friction .
FROM ros:jazzy

SHELL ["/bin/bash", "-o", "pipefail", "-c"]

# Python deps from Ubuntu 24.04's archive, as rosdep would resolve package.xml's keys.
RUN apt-get update \
    && apt-get install -y --no-install-recommends \
        python3-numpy python3-scipy python3-yaml python3-matplotlib python3-pip \
    && rm -rf /var/lib/apt/lists/*

# rosbags (rosbag2 writing) is not packaged for Ubuntu; its deps leave apt's numpy alone.
# --break-system-packages: Ubuntu 24.04 marks its Python as externally managed (PEP 668).
RUN pip3 install --no-cache-dir --break-system-packages rosbags==0.11.9

WORKDIR /ws
# docker/Dockerfile.dockerignore keeps .venv, .git and build output out of the context.
COPY . /ws/src/cnc_friction
RUN source /opt/ros/jazzy/setup.bash && colcon build

# `bash -c '...' --` makes the CMD (or `docker run` arguments) the script's "$@".
ENTRYPOINT ["/bin/bash", "-c", "source /opt/ros/jazzy/setup.bash && source /ws/install/setup.bash && exec \"$@\"", "--"]
CMD ["ros2", "run", "cnc_friction", "cnc-friction", "demo", "--quick"]
