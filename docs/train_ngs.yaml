# Training of the shipped ngs checkpoint (CPU, this 2-core machine):
#   pickstation datagen --config docs/datagen_ngs.yaml --out out/ngs_data --workers 2
#   pickstation train ngs --config docs/train_ngs.yaml --data out/ngs_data --out out/ngs_train
# Every field is documented in perception/training/ngs_train.py (NGSTrainConfig),
# perception/training/ngs_data.py (NGSDataConfig) and perception/detectors/ngs/network.py.
net: {widths: [24, 48, 96, 192], stem: 24}
data: {patches_per_view: 64, scenes: 0, label_share: 0.5, center_depth_offset: 0.012}
epochs: 6
views_per_batch: 4
lr: 0.002
shift_epochs: 2
seed: 0
device: cpu
loader_workers: 1
