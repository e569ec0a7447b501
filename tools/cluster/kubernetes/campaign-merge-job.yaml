# The merge of the shards lander-mc (campaign-indexed-job.yaml) wrote: campaign.json, runs.parquet
# and statistics.parquet on the same
# volume. --merge refuses shards of another scenario, seed, size, format or build and names a
# missing shard; add --compare to compare with LinCov (the Job then fails if a row disagrees).
apiVersion: batch/v1
kind: Job
metadata:
  name: lander-mc-merge
spec:
  backoffLimit: 0
  template:
    spec:
      restartPolicy: Never
      containers:
        - name: merge
          image: registry.example/lander:latest
          command: ["/bin/sh", "-c"]
          args:
            - /usr/local/bin/lander mc --merge /campaign --out /campaign
          volumeMounts:
            - { name: campaign, mountPath: /campaign }
      volumes:
        - name: campaign
          persistentVolumeClaim: { claimName: lander-campaign }
