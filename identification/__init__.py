"""System identification of the PAM arm (``pamarm.identification``): NARX models, arrays in, models out."""
