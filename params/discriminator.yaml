# Parameters of the discriminator node (URSfO's D(s, s')).
/**/discriminator:
  ros__parameters:
    checkpoint: ""                          # path of a ursfo .safetensors checkpoint (required)
    device: cpu                             # auto | cpu | cuda
