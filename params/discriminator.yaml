# Parameters of the discriminator node (URSfO's D(s, s')).
/**/discriminator:
  ros__parameters:
    checkpoint: ""                          # path of a ursfo .safetensors checkpoint (required)
    weights_dir: ""                         # discriminator/weights paths must lie here (empty: the checkpoint's folder)
    torch_threads: 1                        # torch intra-op threads (scores a pair at a time beside the other nodes; 0: every core)
    device: cpu                             # auto | cpu | cuda
