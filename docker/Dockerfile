# CPU image: Debian 12, built by the same script as README's commands.
#   docker build -f docker/Dockerfile -t ddpg-cpp .
#   docker run --rm -v "$PWD/runs:/src/runs" ddpg-cpp train --config configs/pendulum_ou.toml
FROM debian:12
WORKDIR /src
COPY . /src
RUN bash scripts/setup.sh build && rm -rf /var/lib/apt/lists/*
ENTRYPOINT ["/src/build/ddpg"]
CMD ["--help"]
