"""The shared build every command uses: controller IR functions, their lowering, the C library, the inputs."""
