# Training of the shipped grasp heatmap model of the ngs detector (CPU, this 2-core machine):
#   pickstation train ghm --config docs/train_ghm.yaml --data out/ngs_data --out out/ghm_train
# Every field is documented in perception/training/ghm_train.py (GHMTrainConfig) and
# perception/detectors/ngs/heatmap.py (GHMNetConfig).
net: {widths: [16, 32, 64, 96], downsample: 4}
epochs: 10
batch_size: 8
lr: 0.003
seed: 0
device: cpu
