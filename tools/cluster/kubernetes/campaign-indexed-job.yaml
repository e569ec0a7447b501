# A Monte Carlo campaign as a Kubernetes Indexed Job: one shard per completion index, written to
# a shared volume; then the merge as a second Job once this one has completed. Not run in CI
# (there is no cluster here); the same `lander mc` command lines as tools/cluster/slurm.
#
#   kubectl apply -f campaign-indexed-job.yaml         # the shards
#   kubectl wait --for=condition=complete job/lander-mc --timeout=24h
#   kubectl apply -f campaign-merge-job.yaml           # the merge (campaign.json on the volume)
#
# Set the image to one holding the lander binary (built with `cargo build --release -p lander`),
# RUNS, SEED and `completions`/`parallelism` (K shards), and the claim to a ReadWriteMany volume.
apiVersion: batch/v1
kind: Job
metadata:
  name: lander-mc
spec:
  completionMode: Indexed
  completions: 4        # K: the shard count
  parallelism: 4
  backoffLimit: 8       # a failed index is retried alone; its shard is written atomically
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: shard
          image: registry.example/lander:latest
          env:
            - { name: RUNS, value: "2000" }
            - { name: SEED, value: "2031" }
            - { name: SHARDS, value: "4" }
          command: ["/bin/sh", "-c"]
          args:
            - >-
              exec /usr/local/bin/lander mc --runs "$RUNS" --seed "$SEED"
              --shard "$JOB_COMPLETION_INDEX/$SHARDS" --out /campaign --threads 1 --json > /dev/null
          resources:
            requests: { cpu: "1", memory: 1Gi }
          volumeMounts:
            - { name: campaign, mountPath: /campaign }
      volumes:
        - name: campaign
          persistentVolumeClaim: { claimName: lander-campaign }
