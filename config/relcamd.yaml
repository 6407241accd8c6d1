# relcamd configuration (docs/jobs.md, "The daemon"). Installed as /etc/relcam/relcamd.yaml.
# Relative paths are relative to this file's directory. Unknown keys are errors.

# Spool, job states and logs. Default: $STATE_DIRECTORY (systemd's StateDirectory=relcamd,
# i.e. /var/lib/relcamd), else /var/lib/relcamd.
# state_dir: /var/lib/relcamd

# Aberration tables by parameter hash (CACHE/tables) and stitched panoramas by capture-set hash
# (CACHE/panoramas). Default: $CACHE_DIRECTORY, else STATE/cache.
# cache_dir: /var/cache/relcamd

# The caches' size: after every job, least recently used entries are removed until tables and
# panoramas together fit (docs/jobs.md). 0: no limit.
cache_max_mb: 10240

# Job outputs go to OUTPUT_ROOT/JOB_ID/. Default: STATE/output.
# output_root: /var/lib/relcamd/output

# Directories a job may read panoramas and capture sets from. A job's path is relative to one
# of these, or absolute inside one; symlinks that lead out are refused.
input_roots:
  - /usr/share/relcam        # the bundled panoramas (panoramas/city.exr, panoramas/forest.exr)
  - /srv/relcam

# Rasterizer threads for rendering (0: all cores).
threads: 0

# What one job may ask for.
limits:
  max_width: 7680
  max_height: 4320
  max_frames: 100000
  max_total_samples: 4.0e11     # width x height x frames x samples per pixel
  max_supersample: 8
  max_keys: 1000
  max_panorama_mb: 2048
  max_shots: 5000               # shots of a job's capture plan
  max_stitch_width: 16384       # width of a panorama a job stitches

# Render on a Slurm cluster instead of locally (docs/cluster.md); the output root must be on
# storage that every node sees. Uncomment to enable.
# cluster:
#   partition: render
#   frames_per_task: 20
#   attempts: 3
