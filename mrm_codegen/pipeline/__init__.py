"""The shared build between the spec and the commands: IR functions, libraries and numeric inputs."""
